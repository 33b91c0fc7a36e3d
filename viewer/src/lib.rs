//! Everything Rerun: entity paths, timelines, blueprints and loggers.
