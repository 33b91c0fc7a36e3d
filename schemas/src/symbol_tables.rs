//! The cluster stage's tables (`clusters/`): the k sweep (one row per k), the K-means
//! labels of every k (one row per k and image) and the chosen clustering's PSG (one row
//! per image).

use crate::table::table;

table! {
    /// One row of `clusters/sweep.parquet`.
    #[derive(Debug, Clone, PartialEq)]
    pub struct SweepTableRow {
        const NAME = "cluster_sweep";
        const PATH = "clusters/sweep.parquet";
        /// Number of clusters.
        k: u32,
        /// K-means inertia (mean squared distance to the nearest centroid).
        inertia: f64,
        /// Demonstrations with two images in one cluster.
        incorrect: u64,
        /// The same as a share of the demonstrations that have images.
        incorrect_rate: f64,
        /// H(S_{t+1} | S_t, a) of the demonstrated transitions from images, in bits.
        transition_entropy_bits: f64,
    }
}

table! {
    /// One row of `clusters/labels.parquet`: an image's K-means cluster for one k.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct ClusterLabelRow {
        const NAME = "cluster_labels";
        const PATH = "clusters/labels.parquet";
        /// Number of clusters of that fit.
        k: u32,
        /// The image.
        image_id: u64,
        /// Its cluster, 0..k.
        cluster: u32,
    }
}

table! {
    /// One row of `clusters/psg.parquet`: an image's GMM posterior over the chosen k
    /// clusters, and its most probable cluster; the table's shape is k.
    #[derive(Debug, Clone, PartialEq)]
    pub struct PsgRow {
        const NAME = "psg";
        const PATH = "clusters/psg.parquet";
        type Shape = i32;
        /// The image.
        image_id: u64,
        /// The most probable cluster.
        cluster: u32,
        /// The posterior, one probability per cluster.
        psg: Vec<f64>,
    }
}
