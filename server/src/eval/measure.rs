//! One cut's measures, node by node: each node generates its points (separate or unified, as
//! the evaluation asks) and each point is matched to its nearest original.

use cas_protocol::generate::{
    GeneratedPoint, SampleMode, generate_points, generate_unified_points,
};
use cas_protocol::sp::SpDecoder;
use rayon::prelude::*;

use super::nearest::PointIndex;
use super::{EvalError, Pca};
use crate::archive::Archive;

/// Squared distance of `g` to the tangent plane of input point `q` (its normal; none: 0).
pub(super) fn plane_dist2(
    positions: &[[f32; 3]],
    normals: &[[f32; 3]],
    q: usize,
    g: &[f32; 3],
) -> f64 {
    let p = positions[q];
    let n = normals.get(q).copied().unwrap_or([0.0; 3]);
    let d = (g[0] - p[0]) * n[0] + (g[1] - p[1]) * n[1] + (g[2] - p[2]) * n[2];
    f64::from(d * d)
}

/// Everything measured at one cut, as sums.
#[derive(Default, Clone, Copy)]
pub(super) struct Sums {
    pub(super) thesis: f64,
    pub(super) plane: f64,
    /// Angles in degrees, and how many.
    pub(super) normal_deg: f64,
    pub(super) normals: u64,
    /// Squared colour differences over the three channels, in [0, 1] units, and how many
    /// points.
    pub(super) color2: f64,
    pub(super) colors: u64,
}

impl std::ops::Add for Sums {
    type Output = Sums;
    fn add(self, o: Sums) -> Sums {
        Sums {
            thesis: self.thesis + o.thesis,
            plane: self.plane + o.plane,
            normal_deg: self.normal_deg + o.normal_deg,
            normals: self.normals + o.normals,
            color2: self.color2 + o.color2,
            colors: self.colors + o.colors,
        }
    }
}

/// What every node of a cut is measured against.
pub(super) struct CutContext<'a> {
    pub(super) archive: &'a Archive,
    pub(super) decoder: &'a SpDecoder,
    pub(super) positions: &'a [[f32; 3]],
    pub(super) normals: &'a [[f32; 3]],
    /// The input's colours, when the archive has colour too.
    pub(super) colors: Option<&'a [[u8; 3]]>,
    pub(super) pca: Pca,
    pub(super) whole: &'a PointIndex<'a>,
    pub(super) point_map: Option<&'a [u32]>,
    pub(super) starts: &'a [u32],
}

impl CutContext<'_> {
    /// Generates every cut node's points and sums the thesis and plane distances; returns the
    /// generated positions too, for the reverse measure.
    pub(super) fn measure(&self, cut: &[usize]) -> Result<(Sums, Vec<[f32; 3]>), EvalError> {
        let total: usize = cut
            .iter()
            .map(|&i| self.archive.point_count(i) as usize)
            .sum();
        let mut generated = vec![[0f32; 3]; total];
        let mut slices = Vec::with_capacity(cut.len());
        let mut rest = generated.as_mut_slice();
        for &i in cut {
            let (head, tail) = rest.split_at_mut(self.archive.point_count(i) as usize);
            slices.push(head);
            rest = tail;
        }
        let sums = cut
            .par_iter()
            .zip(slices.into_par_iter())
            .map_init(Vec::new, |buf, (&index, out)| {
                self.measure_node(index, out, buf)
            })
            .try_reduce(Sums::default, |a, b| Ok(a + b))?;
        Ok((sums, generated))
    }

    fn measure_node(
        &self,
        index: usize,
        out: &mut [[f32; 3]],
        buf: &mut Vec<GeneratedPoint>,
    ) -> Result<Sums, EvalError> {
        let node = self
            .decoder
            .decode(self.archive.record(index))
            .map_err(|source| EvalError::Decode {
                path: self.archive.path().display().to_string(),
                index,
                source,
            })?;
        let own_points = self.point_map.map(|map| {
            let start = self.starts[index] as usize;
            &map[start..start + out.len()]
        });
        buf.clear();
        let coeffs = match (self.pca, own_points) {
            (Pca::Unified, Some(own)) => Some(crate::sp::unified::unified_coeffs(
                &node,
                own,
                self.positions,
                self.normals,
                self.colors,
            )),
            (Pca::AsBuilt, _) => self
                .archive
                .unified()
                .and_then(|u| u.get(index as u32))
                .copied(),
            _ => None,
        };
        let count = out.len() as u32;
        match coeffs {
            Some(k) => generate_unified_points(&node, &k, count, SampleMode::Quasi, buf),
            None => generate_points(&node, count, SampleMode::Quasi, buf),
        }
        for (o, g) in out.iter_mut().zip(buf.iter()) {
            *o = g.position.to_array();
        }
        // Each generated point's match: the nearest of its node's originals, or of the model.
        let originals: Option<Vec<[f32; 3]>> =
            own_points.map(|own| own.iter().map(|&p| self.positions[p as usize]).collect());
        let own_tree = own_points.zip(originals.as_deref().map(PointIndex::new));
        let one = |g: &GeneratedPoint| {
            let at = g.position.to_array();
            let nearest_in_model = self.whole.nearest(&at);
            let found = match &own_tree {
                Some((own, tree)) => tree.nearest(&at).map(|(i, d2)| (own[i] as usize, d2)),
                None => nearest_in_model,
            };
            let mut sums = Sums::default();
            if let Some((q, _)) = nearest_in_model {
                sums.plane = plane_dist2(self.positions, self.normals, q, &at);
            }
            let Some((q, d2)) = found else { return sums };
            sums.thesis = f64::from(d2);
            if let Some(n) = self.normals.get(q) {
                let dot = g.normal.dot(glam::Vec3::from(*n)).clamp(-1.0, 1.0);
                sums.normal_deg = f64::from(dot).acos().to_degrees();
                sums.normals = 1;
            }
            if let Some(c) = self.colors.and_then(|c| c.get(q)) {
                let want = glam::Vec3::from(c.map(|v| f32::from(v) / 255.0));
                sums.color2 = f64::from((g.color - want).length_squared());
                sums.colors = 1;
            }
            sums
        };
        let add =
            |chunk: &[GeneratedPoint]| chunk.iter().map(one).fold(Sums::default(), |a, b| a + b);
        let sums = if buf.len() > 4096 {
            buf.par_chunks(4096)
                .map(add)
                .reduce(Sums::default, |a, b| a + b)
        } else {
            add(buf)
        };
        Ok(sums)
    }
}
