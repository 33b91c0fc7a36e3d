//! A 2-D projection of the latent space for display: PCA fitted once on the training
//! latents (the top two eigenvectors of their covariance, by power iteration with
//! deflation), so every trace of a run is drawn in the same plane.

/// The fitted projection.
#[derive(Debug, Clone, PartialEq)]
pub struct Projection {
    mean: Vec<f64>,
    axes: [Vec<f64>; 2],
}

fn normalise(v: &mut [f64]) -> f64 {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n > 0.0 {
        v.iter_mut().for_each(|x| *x /= n);
    }
    n
}

impl Projection {
    /// Fits on `points` (each of the same dimension; at least one).
    pub fn fit(points: &[Vec<f32>]) -> Option<Self> {
        let dim = points.first()?.len();
        let n = points.len() as f64;
        let mut mean = vec![0.0; dim];
        for p in points {
            for (m, v) in mean.iter_mut().zip(p) {
                *m += f64::from(*v) / n;
            }
        }
        let mut cov = vec![0.0; dim * dim];
        for p in points {
            let d: Vec<f64> = p
                .iter()
                .zip(&mean)
                .map(|(v, m)| f64::from(*v) - m)
                .collect();
            for i in 0..dim {
                for j in 0..dim {
                    cov[i * dim + j] += d[i] * d[j] / n;
                }
            }
        }
        let mut axes: [Vec<f64>; 2] = [vec![0.0; dim], vec![0.0; dim]];
        for (a, axis) in axes.iter_mut().enumerate() {
            // A fixed, non-degenerate start keeps the result deterministic.
            let mut v: Vec<f64> = (0..dim).map(|i| 1.0 + (i + a) as f64 * 0.01).collect();
            normalise(&mut v);
            let mut eigenvalue = 0.0;
            for _ in 0..200 {
                let mut w: Vec<f64> = (0..dim)
                    .map(|i| (0..dim).map(|j| cov[i * dim + j] * v[j]).sum())
                    .collect();
                eigenvalue = normalise(&mut w);
                v = w;
            }
            for i in 0..dim {
                for j in 0..dim {
                    cov[i * dim + j] -= eigenvalue * v[i] * v[j];
                }
            }
            *axis = v;
        }
        Some(Self { mean, axes })
    }

    /// The 2-D coordinates of a latent.
    pub fn project(&self, z: &[f32]) -> [f32; 2] {
        let coord = |axis: &[f64]| {
            z.iter()
                .zip(&self.mean)
                .zip(axis)
                .map(|((v, m), a)| (f64::from(*v) - m) * a)
                .sum::<f64>() as f32
        };
        [coord(&self.axes[0]), coord(&self.axes[1])]
    }

    /// The same for a latent in f64.
    pub fn project_f64(&self, z: &[f64]) -> [f32; 2] {
        let z: Vec<f32> = z.iter().map(|v| *v as f32).collect();
        self.project(&z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_directions_of_largest_spread() {
        // Spread 10 along x, 3 along y, 0.1 along z.
        let points: Vec<Vec<f32>> = (0..200)
            .map(|i| {
                let t = i as f32 / 200.0 - 0.5;
                let s = ((i * 7) % 13) as f32 / 13.0 - 0.5;
                vec![10.0 * t, 3.0 * s, 0.1 * t * s]
            })
            .collect();
        let p = Projection::fit(&points).unwrap();
        assert!(p.axes[0][0].abs() > 0.99, "{:?}", p.axes[0]);
        assert!(p.axes[1][1].abs() > 0.99, "{:?}", p.axes[1]);
        // A step of 5 along x moves the projection by 5 along its first axis only.
        let (a, b) = (p.project(&[5.0, 0.0, 0.0]), p.project(&[0.0, 0.0, 0.0]));
        let q = [a[0] - b[0], a[1] - b[1]];
        assert!(
            (q[0].abs() - 5.0).abs() < 0.05 && q[1].abs() < 0.05,
            "{q:?}"
        );
        assert!(Projection::fit(&[]).is_none());
    }
}
