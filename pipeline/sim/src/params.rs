//! The simulator's parameters: world geometry, primitive outcome rates, camera, scenario
//! and recorder. Every value has a documented default; [`SimParams::check`] validates
//! them all before anything runs.

use serde::{Deserialize, Serialize};
use unbolt_schemas::Vocabulary;

use unbolt_schemas::{Valid, params};

use crate::SimError;

/// Everything the simulator is configured by (the `[simulate]` config table, less the
/// episode count and seed).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// The battery cover, bolt and obstacle geometry.
    pub world: WorldParams,
    /// The primitives' stochastic outcomes.
    pub primitives: PrimitiveParams,
    /// The eye-in-hand camera.
    pub camera: CameraParams,
    /// Which scenario family episodes come from.
    pub scenario: ScenarioParams,
    /// How episodes are written to MCAP.
    pub recorder: RecorderParams,
}

params! {
    /// Geometry of the cover, the bolt and the obstacle (millimetres).
    #[derive(Debug, Clone, PartialEq)]
    pub struct WorldParams in "sim.world" {
        /// The bolt's nominal position on the cover (what perception believes).
        pub bolt_nominal_mm: [f64; 2] = [120.0, 80.0],
        /// Bolt head size across flats (the default is an M6 hex head).
        pub bolt_across_flats_mm: f64 = 10.0; valid: Valid::Positive,
        /// Washer diameter.
        pub washer_diameter_mm: f64 = 15.0; valid: Valid::Positive,
        /// An obstacle closer than this to the bolt's axis blocks Insert (the socket's outer radius
        /// plus a margin).
        pub clearance_radius_mm: f64 = 11.0; valid: Valid::Positive,
        /// Range of the wood block's length.
        pub obstacle_length_mm: [f64; 2] = [22.0, 34.0],
        /// Range of the wood block's width.
        pub obstacle_width_mm: [f64; 2] = [9.0, 15.0],
        /// Range of the distance from the target bolt to a neighbouring bolt.
        pub neighbour_distance_mm: [f64; 2] = [19.0, 27.0],
    }
}

params! {
    /// Outcome models of the five primitives.
    #[derive(Debug, Clone, PartialEq)]
    pub struct PrimitiveParams in "sim.primitives" {
        /// Approach lands at the nominal position plus N(0, σ²) per axis. The default puts
        /// about a third of approaches within the Insert tolerance.
        pub approach_sigma_mm: f64 = 1.6; valid: Valid::Positive,
        /// Insert fits the socket when the misalignment is below this.
        pub insert_tolerance_mm: f64 = 1.5; valid: Valid::Positive,
        /// Mate leaves a residual of N(0, σ²) per axis.
        pub mate_residual_sigma_mm: f64 = 0.35; valid: Valid::Positive,
        /// Probability that Mate ends outside tolerance even with the bolt in view (what
        /// gives AMMID sequences).
        pub mate_failure_rate: f64 = 0.08; valid: Valid::Probability,
        /// Mate only sees the bolt when it is within this distance of the image centre.
        pub mate_view_radius_mm: f64 = 11.0; valid: Valid::Positive,
        /// Probability that Push clears the obstacle out of the clearance zone; otherwise it moves
        /// it only part of the way.
        pub push_success_rate: f64 = 0.85; valid: Valid::Probability,
        /// A cleared obstacle ends this much beyond the clearance radius (a uniform range).
        pub push_clear_margin_mm: [f64; 2] = [1.0, 6.0],
        /// Probability that Push disturbs the tool position.
        pub push_disturb_rate: f64 = 0.25; valid: Valid::Probability,
        /// A disturbance moves the tool by N(0, σ²) per axis.
        pub push_disturb_sigma_mm: f64 = 1.5; valid: Valid::Positive,
        /// The expert gives up after this many primitives.
        pub max_actions: u32 = 12; valid: Valid::AtLeast(2.0),
    }
}

/// How camera images are stored in the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageEncoding {
    /// `sensor_msgs/msg/Image`, rgb8.
    #[default]
    Rgb8,
    /// `sensor_msgs/msg/CompressedImage`, png.
    Png,
}

unbolt_schemas::vocabulary!(ImageEncoding {
    Rgb8 => "rgb8": "sensor_msgs/msg/Image, rgb8",
    Png => "png": "sensor_msgs/msg/CompressedImage, png",
});

params! {
    /// The eye-in-hand camera, looking down the tool axis.
    #[derive(Debug, Clone, PartialEq)]
    pub struct CameraParams in "sim.camera" {
        /// Image width and height in pixels (square): the default is for the CPU, the
        /// paper's preset is 256.
        pub resolution_px: u32 = 64; valid: Valid::Between(16.0, 1024.0),
        /// Width of the cover area seen at the working distance.
        pub field_of_view_mm: f64 = 28.0; valid: Valid::Positive,
        /// 0 (clean) to 1 (hard): scales sensor noise, lighting and contrast variation and how
        /// often distractors appear.
        pub difficulty: f64 = 0.5; valid: Valid::Probability,
        /// How images are logged.
        pub encoding: ImageEncoding = ImageEncoding::Rgb8,
        /// Every episode sees the same cover, brushing, neighbouring features and light direction
        /// (only the state, the exposure jitter and the noise change), like one battery pack in one
        /// cell. Off, each episode has a look of its own.
        pub fixed_scene: bool = false,
    }
}

/// The scenario families of docs/design.md §1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioKind {
    /// Episodes of a requested type (AI, API, AMI, APMI), no bolt shift.
    #[default]
    Static,
    /// The true bolt is shifted from its nominal position by N(0, σ²) per axis.
    BoltShift,
    /// An obstacle is placed at N(0, σ²) per axis from the bolt.
    Obstacle,
}

unbolt_schemas::vocabulary!(ScenarioKind {
    Static => "static": "episodes of a requested type (AI, API, AMI, APMI), no bolt shift",
    BoltShift => "bolt-shift": "the true bolt is shifted from its nominal position by N(0, σ²)",
    Obstacle => "obstacle": "an obstacle is placed at N(0, σ²) from the bolt",
});

impl ScenarioKind {
    /// The name logged in EpisodeStart.
    pub fn name(self) -> &'static str {
        Vocabulary::name(self)
    }
}

/// The four static episode types: the minimal sequence up to Insert (paper Table 2).
/// On the command line the full sequence is accepted too (`--type AMID` = `AMI`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum StaticType {
    /// Aligned and clear after Approach.
    #[serde(rename = "AI")]
    Ai,
    /// Aligned but blocked.
    #[serde(rename = "API")]
    Api,
    /// Misaligned and clear.
    #[serde(rename = "AMI")]
    Ami,
    /// Misaligned and blocked.
    #[serde(rename = "APMI")]
    Apmi,
}

unbolt_schemas::vocabulary!(StaticType {
    Ai => "AI" | "AID": "aligned and clear after Approach",
    Api => "API" | "APID": "aligned but blocked",
    Ami => "AMI" | "AMID": "misaligned and clear",
    Apmi => "APMI" | "APMID": "misaligned and blocked",
});

impl StaticType {
    /// All four, in the paper's order.
    pub const ALL: [StaticType; 4] = [Self::Ai, Self::Api, Self::Ami, Self::Apmi];

    /// Its name (AI, …).
    pub fn name(self) -> &'static str {
        Vocabulary::name(self)
    }

    /// Whether the tool is within tolerance after Approach.
    pub fn aligned(self) -> bool {
        matches!(self, Self::Ai | Self::Api)
    }

    /// Whether an obstacle blocks.
    pub fn blocked(self) -> bool {
        matches!(self, Self::Api | Self::Apmi)
    }
}

params! {
    /// Which episodes to make.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ScenarioParams in "sim.scenario" {
        /// The family.
        pub kind: ScenarioKind = ScenarioKind::Static,
        /// For static episodes: one type for all, or none for the mix below.
        pub static_type: Option<StaticType> = None,
        /// For static episodes without a type: the weights of AI, API, AMI, APMI (the
        /// default is the paper's Table 2 counts).
        pub static_mix: [f64; 4] = [1002.0, 523.0, 952.0, 527.0],
        /// σ of the bolt shift or of the obstacle placement.
        pub sigma_mm: f64 = 3.0; valid: Valid::NonNegative,
        /// Share of static episodes whose misalignment after Approach lies within 20 % of the
        /// Insert tolerance, the hard cases.
        pub near_tolerance_share: f64 = 0.15; valid: Valid::Probability,
        /// Probability that a clear static episode still has a wood block in view, outside the
        /// clearance zone (a distractor). Scaled by the camera difficulty ×2.
        pub distractor_obstacle_rate: f64 = 0.3; valid: Valid::Probability,
    }
}

params! {
    /// How episodes are laid out in MCAP files.
    #[derive(Debug, Clone, PartialEq)]
    pub struct RecorderParams in "sim.recorder" {
        /// A new file is started after this many episodes.
        pub episodes_per_file: u32 = 250; valid: Valid::AtLeast(1.0),
        /// Uncompressed MCAP chunk size.
        pub chunk_size_bytes: u64 = 1 << 20; valid: Valid::AtLeast(1024.0),
        /// Keep episodes with a retried primitive (AMMID, APPID, …).
        pub keep_repeated: bool = true,
        /// Log time of episode 0's start, nanoseconds since the Unix epoch; episode i starts
        /// `episode_spacing_secs` × i later. The default is 2026-01-01.
        pub start_time_nanos: u64 = 1_767_225_600_000_000_000,
        /// Time between episode starts.
        pub episode_spacing_secs: u64 = 120; valid: Valid::AtLeast(1.0),
    }
}

fn positive(name: &'static str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SimError::Param {
            name,
            reason: format!("must be a positive number, got {value}"),
        })
    }
}

fn range(name: &'static str, [lo, hi]: [f64; 2]) -> Result<(), SimError> {
    if lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi {
        Ok(())
    } else {
        Err(SimError::Param {
            name,
            reason: format!("must be a range [low, high] with 0 <= low <= high, got [{lo}, {hi}]"),
        })
    }
}

/// `Err` for `name` unless `ok`.
fn ensure(ok: bool, name: &'static str, reason: impl FnOnce() -> String) -> Result<(), SimError> {
    if ok {
        Ok(())
    } else {
        Err(SimError::Param {
            name,
            reason: reason(),
        })
    }
}

impl unbolt_run::Check for SimParams {
    type Error = SimError;

    /// Validates every value; the error names the parameter and the problem.
    fn check(&self) -> Result<(), SimError> {
        self.world.check()?;
        self.primitives.check()?;
        self.camera.check()?;
        self.scenario.check()?;
        self.recorder.check()
    }
}

impl WorldParams {
    fn check(&self) -> Result<(), SimError> {
        let w = self;
        w.check_declared()?;
        ensure(
            w.bolt_nominal_mm.iter().all(|v| v.is_finite()),
            "sim.world.bolt_nominal_mm",
            || "must be finite".into(),
        )?;
        ensure(
            w.clearance_radius_mm > w.washer_diameter_mm / 2.0,
            "sim.world.clearance_radius_mm",
            || {
                format!(
                    "must exceed the washer radius ({} mm)",
                    w.washer_diameter_mm / 2.0
                )
            },
        )?;
        range("sim.world.obstacle_length_mm", w.obstacle_length_mm)?;
        range("sim.world.obstacle_width_mm", w.obstacle_width_mm)?;
        range("sim.world.neighbour_distance_mm", w.neighbour_distance_mm)?;
        positive("sim.world.obstacle_length_mm[0]", w.obstacle_length_mm[0])?;
        positive("sim.world.obstacle_width_mm[0]", w.obstacle_width_mm[0])
    }
}

impl PrimitiveParams {
    fn check(&self) -> Result<(), SimError> {
        let p = self;
        p.check_declared()?;
        ensure(
            p.mate_view_radius_mm > 2.0 * p.insert_tolerance_mm,
            "sim.primitives.mate_view_radius_mm",
            || {
                "must exceed twice the Insert tolerance, or misaligned static episodes cannot be made".into()
            },
        )?;
        range(
            "sim.primitives.push_clear_margin_mm",
            p.push_clear_margin_mm,
        )
    }
}

impl CameraParams {
    fn check(&self) -> Result<(), SimError> {
        Ok(self.check_declared()?)
    }
}

impl ScenarioParams {
    fn check(&self) -> Result<(), SimError> {
        let s = self;
        s.check_declared()?;
        ensure(
            s.static_mix.iter().all(|w| w.is_finite() && *w >= 0.0)
                && s.static_mix.iter().sum::<f64>() > 0.0,
            "sim.scenario.static_mix",
            || {
                format!(
                    "must be four non-negative weights with a positive sum, got {:?}",
                    s.static_mix
                )
            },
        )
    }
}

impl RecorderParams {
    fn check(&self) -> Result<(), SimError> {
        Ok(self.check_declared()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_run::Check;

    #[test]
    fn choice_names_are_the_config_names() {
        unbolt_schemas::assert_serde_names::<ScenarioKind>();
        unbolt_schemas::assert_serde_names::<StaticType>();
        unbolt_schemas::assert_serde_names::<ImageEncoding>();
        assert_eq!(StaticType::from_name("AMID"), Some(StaticType::Ami));
    }

    #[test]
    fn defaults_are_valid() {
        SimParams::default().check().unwrap();
    }

    #[test]
    fn bad_values_name_the_parameter() {
        let mut p = SimParams::default();
        p.primitives.mate_failure_rate = 1.5;
        assert!(
            p.check()
                .unwrap_err()
                .to_string()
                .contains("sim.primitives.mate_failure_rate")
        );
        let mut p = SimParams::default();
        p.camera.resolution_px = 3;
        assert!(
            p.check()
                .unwrap_err()
                .to_string()
                .contains("sim.camera.resolution_px")
        );
        let mut p = SimParams::default();
        p.scenario.static_mix = [0.0; 4];
        assert!(
            p.check()
                .unwrap_err()
                .to_string()
                .contains("sim.scenario.static_mix")
        );
    }
}
