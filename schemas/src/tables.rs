//! The dataset tables every later stage reads (`dataset/`): their Arrow schemas (field
//! names, types, nullability, the schema version in the metadata) and row types that
//! convert to and from record batches.

use std::sync::Arc;

use arrow::array::{
    ArrayRef, BinaryBuilder, BooleanBuilder, Float64Builder, Int64Builder, RecordBatch,
    StringBuilder, UInt32Builder, UInt64Builder,
};
use arrow::datatypes::{DataType, Field, SchemaRef};

use crate::columns::{
    TableError, batch, binaries, bools, col, f64s, i64s, opt_f64, opt_str, opt_u64, required,
    schema, strings, u32s, u64s,
};

/// One row of `dataset/episodes`.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    /// Unique episode id.
    pub episode_id: String,
    /// The MCAP file it came from (as given to ingest).
    pub source_file: String,
    /// Scenario family (static, bolt-shift, obstacle, or a free name).
    pub scenario: String,
    /// Global seed, when the log says.
    pub seed: Option<u64>,
    /// Index under the seed, when the log says.
    pub episode_index: Option<u64>,
    /// Scenario σ (mm), when the log says.
    pub sigma_mm: Option<f64>,
    /// Requested static type, if any.
    pub requested_type: Option<String>,
    /// Sequence type (AMID …).
    pub sequence_type: String,
    /// Steps including step 0.
    pub num_steps: u32,
    /// Images.
    pub num_images: u32,
    /// Final symbolic state (s0, s1, s2).
    pub final_symbol: String,
    /// Log time of the start (ns).
    pub start_time_ns: i64,
}

impl EpisodeRow {
    /// The table's name.
    pub const TABLE: &'static str = "episodes";

    /// The Arrow schema of `dataset/episodes`.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new(col::EPISODE_ID, DataType::Utf8, false),
                Field::new(col::SOURCE_FILE, DataType::Utf8, false),
                Field::new(col::SCENARIO, DataType::Utf8, false),
                Field::new(col::SEED, DataType::UInt64, true),
                Field::new(col::EPISODE_INDEX, DataType::UInt64, true),
                Field::new(col::SIGMA_MM, DataType::Float64, true),
                Field::new(col::REQUESTED_TYPE, DataType::Utf8, true),
                Field::new(col::SEQUENCE_TYPE, DataType::Utf8, false),
                Field::new(col::NUM_STEPS, DataType::UInt32, false),
                Field::new(col::NUM_IMAGES, DataType::UInt32, false),
                Field::new(col::FINAL_SYMBOL, DataType::Utf8, false),
                Field::new(col::START_TIME_NS, DataType::Int64, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let mut c = (
            StringBuilder::new(),
            StringBuilder::new(),
            StringBuilder::new(),
            UInt64Builder::new(),
            UInt64Builder::new(),
            Float64Builder::new(),
            StringBuilder::new(),
            StringBuilder::new(),
            UInt32Builder::new(),
            UInt32Builder::new(),
            StringBuilder::new(),
            Int64Builder::new(),
        );
        for r in rows {
            c.0.append_value(&r.episode_id);
            c.1.append_value(&r.source_file);
            c.2.append_value(&r.scenario);
            c.3.append_option(r.seed);
            c.4.append_option(r.episode_index);
            c.5.append_option(r.sigma_mm);
            c.6.append_option(r.requested_type.as_deref());
            c.7.append_value(&r.sequence_type);
            c.8.append_value(r.num_steps);
            c.9.append_value(r.num_images);
            c.10.append_value(&r.final_symbol);
            c.11.append_value(r.start_time_ns);
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(c.0.finish()),
            Arc::new(c.1.finish()),
            Arc::new(c.2.finish()),
            Arc::new(c.3.finish()),
            Arc::new(c.4.finish()),
            Arc::new(c.5.finish()),
            Arc::new(c.6.finish()),
            Arc::new(c.7.finish()),
            Arc::new(c.8.finish()),
            Arc::new(c.9.finish()),
            Arc::new(c.10.finish()),
            Arc::new(c.11.finish()),
        ];
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (id, src, sc) = (
            strings(b, t, col::EPISODE_ID)?,
            strings(b, t, col::SOURCE_FILE)?,
            strings(b, t, col::SCENARIO)?,
        );
        let (seed, idx, sigma) = (
            u64s(b, t, col::SEED)?,
            u64s(b, t, col::EPISODE_INDEX)?,
            f64s(b, t, col::SIGMA_MM)?,
        );
        let (req, ty, fin) = (
            strings(b, t, col::REQUESTED_TYPE)?,
            strings(b, t, col::SEQUENCE_TYPE)?,
            strings(b, t, col::FINAL_SYMBOL)?,
        );
        let (steps, imgs, start) = (
            u32s(b, t, col::NUM_STEPS)?,
            u32s(b, t, col::NUM_IMAGES)?,
            i64s(b, t, col::START_TIME_NS)?,
        );
        (0..b.num_rows())
            .map(|i| {
                Ok(Self {
                    episode_id: required(opt_str(id, i), t, col::EPISODE_ID, i)?,
                    source_file: required(opt_str(src, i), t, col::SOURCE_FILE, i)?,
                    scenario: required(opt_str(sc, i), t, col::SCENARIO, i)?,
                    seed: opt_u64(seed, i),
                    episode_index: opt_u64(idx, i),
                    sigma_mm: opt_f64(sigma, i),
                    requested_type: opt_str(req, i),
                    sequence_type: required(opt_str(ty, i), t, col::SEQUENCE_TYPE, i)?,
                    num_steps: steps.value(i),
                    num_images: imgs.value(i),
                    final_symbol: required(opt_str(fin, i), t, col::FINAL_SYMBOL, i)?,
                    start_time_ns: start.value(i),
                })
            })
            .collect()
    }
}

/// One row of `dataset/steps`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StepRow {
    /// The episode.
    pub episode_id: String,
    /// 0 = the initial reading; then one step per primitive.
    pub step: u32,
    /// The primitive that led to this step (none at step 0).
    pub action: Option<String>,
    /// `image` or `symbol`.
    pub observation: String,
    /// The symbol for symbol steps.
    pub symbol: Option<String>,
    /// The image for image steps.
    pub image_id: Option<u64>,
    /// Log time of the observation (ns).
    pub log_time_ns: i64,
}

impl StepRow {
    /// The table's name.
    pub const TABLE: &'static str = "steps";
    /// `observation` of an image step.
    pub const OBSERVATION_IMAGE: &'static str = "image";
    /// `observation` of a symbol step.
    pub const OBSERVATION_SYMBOL: &'static str = "symbol";

    /// The Arrow schema of `dataset/steps`.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new(col::EPISODE_ID, DataType::Utf8, false),
                Field::new(col::STEP, DataType::UInt32, false),
                Field::new(col::ACTION, DataType::Utf8, true),
                Field::new(col::OBSERVATION, DataType::Utf8, false),
                Field::new(col::SYMBOL, DataType::Utf8, true),
                Field::new(col::IMAGE_ID, DataType::UInt64, true),
                Field::new(col::LOG_TIME_NS, DataType::Int64, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let (mut id, mut step, mut action, mut obs) = (
            StringBuilder::new(),
            UInt32Builder::new(),
            StringBuilder::new(),
            StringBuilder::new(),
        );
        let (mut sym, mut img, mut time) = (
            StringBuilder::new(),
            UInt64Builder::new(),
            Int64Builder::new(),
        );
        for r in rows {
            id.append_value(&r.episode_id);
            step.append_value(r.step);
            action.append_option(r.action.as_deref());
            obs.append_value(&r.observation);
            sym.append_option(r.symbol.as_deref());
            img.append_option(r.image_id);
            time.append_value(r.log_time_ns);
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(id.finish()),
            Arc::new(step.finish()),
            Arc::new(action.finish()),
            Arc::new(obs.finish()),
            Arc::new(sym.finish()),
            Arc::new(img.finish()),
            Arc::new(time.finish()),
        ];
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (id, step, action) = (
            strings(b, t, col::EPISODE_ID)?,
            u32s(b, t, col::STEP)?,
            strings(b, t, col::ACTION)?,
        );
        let (obs, sym, img) = (
            strings(b, t, col::OBSERVATION)?,
            strings(b, t, col::SYMBOL)?,
            u64s(b, t, col::IMAGE_ID)?,
        );
        let time = i64s(b, t, col::LOG_TIME_NS)?;
        (0..b.num_rows())
            .map(|i| {
                Ok(Self {
                    episode_id: required(opt_str(id, i), t, col::EPISODE_ID, i)?,
                    step: step.value(i),
                    action: opt_str(action, i),
                    observation: required(opt_str(obs, i), t, col::OBSERVATION, i)?,
                    symbol: opt_str(sym, i),
                    image_id: opt_u64(img, i),
                    log_time_ns: time.value(i),
                })
            })
            .collect()
    }
}

/// One row of `dataset/images`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageRow {
    /// Unique image id: (ordinal of the source file among ingest's inputs) << 32 | the
    /// image's ordinal within that file.
    pub image_id: u64,
    /// The episode.
    pub episode_id: String,
    /// The step whose observation it is.
    pub step: u32,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Pixel encoding of `data`: always `rgb8` after ingest.
    pub encoding: String,
    /// `width * height * 3` bytes, row-major RGB.
    pub data: Vec<u8>,
}

impl ImageRow {
    /// The table's name.
    pub const TABLE: &'static str = "images";

    /// The Arrow schema of `dataset/images`.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new(col::IMAGE_ID, DataType::UInt64, false),
                Field::new(col::EPISODE_ID, DataType::Utf8, false),
                Field::new(col::STEP, DataType::UInt32, false),
                Field::new(col::WIDTH, DataType::UInt32, false),
                Field::new(col::HEIGHT, DataType::UInt32, false),
                Field::new(col::ENCODING, DataType::Utf8, false),
                Field::new(col::DATA, DataType::Binary, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let (mut img, mut id, mut step) = (
            UInt64Builder::new(),
            StringBuilder::new(),
            UInt32Builder::new(),
        );
        let (mut w, mut h, mut enc, mut data) = (
            UInt32Builder::new(),
            UInt32Builder::new(),
            StringBuilder::new(),
            BinaryBuilder::new(),
        );
        for r in rows {
            img.append_value(r.image_id);
            id.append_value(&r.episode_id);
            step.append_value(r.step);
            w.append_value(r.width);
            h.append_value(r.height);
            enc.append_value(&r.encoding);
            data.append_value(&r.data);
        }
        let columns: Vec<ArrayRef> = vec![
            Arc::new(img.finish()),
            Arc::new(id.finish()),
            Arc::new(step.finish()),
            Arc::new(w.finish()),
            Arc::new(h.finish()),
            Arc::new(enc.finish()),
            Arc::new(data.finish()),
        ];
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (img, id, step) = (
            u64s(b, t, col::IMAGE_ID)?,
            strings(b, t, col::EPISODE_ID)?,
            u32s(b, t, col::STEP)?,
        );
        let (w, h, enc, data) = (
            u32s(b, t, col::WIDTH)?,
            u32s(b, t, col::HEIGHT)?,
            strings(b, t, col::ENCODING)?,
            binaries(b, t, col::DATA)?,
        );
        (0..b.num_rows())
            .map(|i| {
                Ok(Self {
                    image_id: img.value(i),
                    episode_id: required(opt_str(id, i), t, col::EPISODE_ID, i)?,
                    step: step.value(i),
                    width: w.value(i),
                    height: h.value(i),
                    encoding: required(opt_str(enc, i), t, col::ENCODING, i)?,
                    data: data.value(i).to_vec(),
                })
            })
            .collect()
    }
}

/// One row of `dataset/ground_truth` (kept apart from the other tables so that training
/// cannot read it by accident).
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruthRow {
    /// The episode.
    pub episode_id: String,
    /// The step it follows.
    pub step: u32,
    /// True bolt minus tool, x (mm).
    pub bolt_offset_x_mm: f64,
    /// True bolt minus tool, y (mm).
    pub bolt_offset_y_mm: f64,
    /// Length of the offset (mm).
    pub misalignment_mm: f64,
    /// Within the Insert tolerance.
    pub aligned: bool,
    /// An obstacle intrudes into the clearance zone.
    pub blocked: bool,
    /// s1.
    pub socket_fitted: bool,
    /// s2.
    pub bolt_removed: bool,
    /// An obstacle exists.
    pub obstacle_present: bool,
}

impl GroundTruthRow {
    /// The table's name.
    pub const TABLE: &'static str = "ground_truth";

    /// The Arrow schema of `dataset/ground_truth`.
    pub fn schema() -> SchemaRef {
        schema(
            Self::TABLE,
            vec![
                Field::new(col::EPISODE_ID, DataType::Utf8, false),
                Field::new(col::STEP, DataType::UInt32, false),
                Field::new(col::BOLT_OFFSET_X_MM, DataType::Float64, false),
                Field::new(col::BOLT_OFFSET_Y_MM, DataType::Float64, false),
                Field::new(col::MISALIGNMENT_MM, DataType::Float64, false),
                Field::new(col::ALIGNED, DataType::Boolean, false),
                Field::new(col::BLOCKED, DataType::Boolean, false),
                Field::new(col::SOCKET_FITTED, DataType::Boolean, false),
                Field::new(col::BOLT_REMOVED, DataType::Boolean, false),
                Field::new(col::OBSTACLE_PRESENT, DataType::Boolean, false),
            ],
        )
    }

    /// Rows to a batch.
    pub fn to_batch(rows: &[Self]) -> Result<RecordBatch, TableError> {
        let (mut id, mut step) = (StringBuilder::new(), UInt32Builder::new());
        let mut floats = [
            Float64Builder::new(),
            Float64Builder::new(),
            Float64Builder::new(),
        ];
        let mut flags = [
            BooleanBuilder::new(),
            BooleanBuilder::new(),
            BooleanBuilder::new(),
            BooleanBuilder::new(),
            BooleanBuilder::new(),
        ];
        for r in rows {
            id.append_value(&r.episode_id);
            step.append_value(r.step);
            for (b, v) in
                floats
                    .iter_mut()
                    .zip([r.bolt_offset_x_mm, r.bolt_offset_y_mm, r.misalignment_mm])
            {
                b.append_value(v);
            }
            for (b, v) in flags.iter_mut().zip([
                r.aligned,
                r.blocked,
                r.socket_fitted,
                r.bolt_removed,
                r.obstacle_present,
            ]) {
                b.append_value(v);
            }
        }
        let mut columns: Vec<ArrayRef> = vec![Arc::new(id.finish()), Arc::new(step.finish())];
        columns.extend(floats.iter_mut().map(|b| Arc::new(b.finish()) as ArrayRef));
        columns.extend(flags.iter_mut().map(|b| Arc::new(b.finish()) as ArrayRef));
        batch(Self::TABLE, Self::schema(), columns)
    }

    /// A batch back to rows.
    pub fn from_batch(b: &RecordBatch) -> Result<Vec<Self>, TableError> {
        let t = Self::TABLE;
        let (id, step) = (strings(b, t, col::EPISODE_ID)?, u32s(b, t, col::STEP)?);
        let (x, y, m) = (
            f64s(b, t, col::BOLT_OFFSET_X_MM)?,
            f64s(b, t, col::BOLT_OFFSET_Y_MM)?,
            f64s(b, t, col::MISALIGNMENT_MM)?,
        );
        let (al, bl) = (bools(b, t, col::ALIGNED)?, bools(b, t, col::BLOCKED)?);
        let (fit, rem, obs) = (
            bools(b, t, col::SOCKET_FITTED)?,
            bools(b, t, col::BOLT_REMOVED)?,
            bools(b, t, col::OBSTACLE_PRESENT)?,
        );
        (0..b.num_rows())
            .map(|i| {
                Ok(Self {
                    episode_id: required(opt_str(id, i), t, col::EPISODE_ID, i)?,
                    step: step.value(i),
                    bolt_offset_x_mm: x.value(i),
                    bolt_offset_y_mm: y.value(i),
                    misalignment_mm: m.value(i),
                    aligned: al.value(i),
                    blocked: bl.value(i),
                    socket_fitted: fit.value(i),
                    bolt_removed: rem.value(i),
                    obstacle_present: obs.value(i),
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::columns::{META_SCHEMA_VERSION, META_TABLE, TABLE_SCHEMA_VERSION};

    #[test]
    fn rows_round_trip_through_batches() {
        let episodes = vec![EpisodeRow {
            episode_id: "static-s0-e000001".into(),
            source_file: "raw/demos-0000.mcap".into(),
            scenario: "static".into(),
            seed: Some(0),
            episode_index: Some(1),
            sigma_mm: None,
            requested_type: Some("AMI".into()),
            sequence_type: "AMID".into(),
            num_steps: 5,
            num_images: 2,
            final_symbol: "s2".into(),
            start_time_ns: 17,
        }];
        assert_eq!(
            EpisodeRow::from_batch(&EpisodeRow::to_batch(&episodes).unwrap()).unwrap(),
            episodes
        );
        let steps = vec![
            StepRow {
                episode_id: "e".into(),
                step: 0,
                action: None,
                observation: "symbol".into(),
                symbol: Some("s0".into()),
                image_id: None,
                log_time_ns: 1,
            },
            StepRow {
                episode_id: "e".into(),
                step: 1,
                action: Some("Approach".into()),
                observation: "image".into(),
                symbol: None,
                image_id: Some(4),
                log_time_ns: 2,
            },
        ];
        assert_eq!(
            StepRow::from_batch(&StepRow::to_batch(&steps).unwrap()).unwrap(),
            steps
        );
        let images = vec![ImageRow {
            image_id: 4,
            episode_id: "e".into(),
            step: 1,
            width: 1,
            height: 1,
            encoding: "rgb8".into(),
            data: vec![1, 2, 3],
        }];
        assert_eq!(
            ImageRow::from_batch(&ImageRow::to_batch(&images).unwrap()).unwrap(),
            images
        );
        let truth = vec![GroundTruthRow {
            episode_id: "e".into(),
            step: 1,
            bolt_offset_x_mm: 0.5,
            bolt_offset_y_mm: -0.25,
            misalignment_mm: 0.56,
            aligned: true,
            blocked: false,
            socket_fitted: false,
            bolt_removed: false,
            obstacle_present: true,
        }];
        assert_eq!(
            GroundTruthRow::from_batch(&GroundTruthRow::to_batch(&truth).unwrap()).unwrap(),
            truth
        );
    }

    #[test]
    fn schemas_carry_their_version_and_name() {
        for (schema, name) in [
            (EpisodeRow::schema(), "episodes"),
            (StepRow::schema(), "steps"),
            (ImageRow::schema(), "images"),
            (GroundTruthRow::schema(), "ground_truth"),
        ] {
            assert_eq!(schema.metadata()[META_SCHEMA_VERSION], TABLE_SCHEMA_VERSION);
            assert_eq!(schema.metadata()[META_TABLE], name);
        }
    }

    #[test]
    fn a_wrong_column_type_is_named() {
        let rows = vec![StepRow {
            episode_id: "e".into(),
            step: 0,
            action: None,
            observation: "symbol".into(),
            symbol: None,
            image_id: None,
            log_time_ns: 0,
        }];
        let b = StepRow::to_batch(&rows).unwrap();
        let err = EpisodeRow::from_batch(&b).unwrap_err();
        assert!(err.to_string().contains("source_file"), "{err}");
    }
}
