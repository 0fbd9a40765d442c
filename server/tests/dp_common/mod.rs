//! Shared helpers of the differential point tests: real-data loading, analytic meshes and the
//! coverage check ("every dense sample of the original surface lies in the orthographic
//! projection of some kept rectangle").
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use cas_protocol::dp::DpNode;
use cas_server::dp::PatchSet;
use cas_server::import::{ImportOptions, PointCloud, import_paths};
use glam::{DVec3, Vec3};

pub fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipping: {} not found", dir.display());
        None
    }
}

pub fn load_mesh(name: &str) -> Option<PointCloud> {
    let path = data_dir()?.join("meshes").join(name);
    let opts = ImportOptions {
        compute_normals: false,
        ..ImportOptions::default()
    };
    Some(import_paths(&[path], &opts).expect("mesh imports"))
}

pub fn load_patches(name: &str) -> Option<PatchSet> {
    Some(
        cas_server::dp::read_bpt(&data_dir()?.join("patches").join(name))
            .expect("patch file parses"),
    )
}

/// Mesh from f64 positions and faces, as the importer would give it.
pub fn cloud(positions: &[DVec3], faces: Vec<[u32; 3]>) -> PointCloud {
    PointCloud {
        offset: [0.0; 3],
        positions: positions.iter().map(|p| p.as_vec3().to_array()).collect(),
        normals: Vec::new(),
        colors: None,
        faces: Some(faces),
    }
}

/// A (rows × cols) vertex grid triangulated with alternating diagonals; `wrap_cols` closes
/// the grid around (cylinder, torus), `wrap_rows` closes it the other way (torus).
pub fn grid_faces(rows: usize, cols: usize, wrap_rows: bool, wrap_cols: bool) -> Vec<[u32; 3]> {
    let at = |r: usize, c: usize| ((r % rows) * cols + (c % cols)) as u32;
    let mut faces = Vec::new();
    let row_cells = if wrap_rows { rows } else { rows - 1 };
    let col_cells = if wrap_cols { cols } else { cols - 1 };
    for r in 0..row_cells {
        for c in 0..col_cells {
            let (a, b, cc, d) = (at(r, c), at(r + 1, c), at(r + 1, c + 1), at(r, c + 1));
            if (r + c) % 2 == 0 {
                faces.push([a, b, cc]);
                faces.push([a, cc, d]);
            } else {
                faces.push([a, b, d]);
                faces.push([b, cc, d]);
            }
        }
    }
    faces
}

/// Icosphere of radius `radius` after `levels` subdivisions, outward-facing.
pub fn icosphere(radius: f64, levels: u32) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut points: Vec<DVec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| DVec3::from(*p).normalize())
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mids: HashMap<(u32, u32), u32> = HashMap::new();
        let mut mid = |a: u32, b: u32, points: &mut Vec<DVec3>| {
            *mids.entry((a.min(b), a.max(b))).or_insert_with(|| {
                points.push((points[a as usize] + points[b as usize]).normalize());
                (points.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let (ab, bc, ca) = (
                mid(a, b, &mut points),
                mid(b, c, &mut points),
                mid(c, a, &mut points),
            );
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    (points.into_iter().map(|p| p * radius).collect(), faces)
}

/// Exact principal curvatures (thesis sign, normal (−f_x, −f_y, 1)) of a height field from
/// its derivatives: returns (λ_u, λ_v) with |λ_u| ≥ |λ_v|.
pub fn monge_curvatures(fx: f64, fy: f64, fxx: f64, fxy: f64, fyy: f64) -> (f64, f64) {
    let w = (1.0 + fx * fx + fy * fy).sqrt();
    let (e, f, g) = (1.0 + fx * fx, fx * fy, 1.0 + fy * fy);
    let (l, m, n) = (fxx / w, fxy / w, fyy / w);
    let det = e * g - f * f;
    let gauss = (l * n - m * m) / det;
    let mean = (e * n - 2.0 * f * m + g * l) / (2.0 * det);
    let root = (mean * mean - gauss).max(0.0).sqrt();
    let (k1, k2) = (mean + root, mean - root);
    if k1.abs() >= k2.abs() {
        (k1, k2)
    } else {
        (k2, k1)
    }
}

/// One dense sample of the original surface: position and unit normal.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceSample {
    pub position: Vec3,
    pub normal: Vec3,
}

/// Random points on the triangles (`per_face` each, area-independent so small triangles are
/// tested as hard as big ones) plus every face's first vertex. The sample normal is the
/// barycentric blend of area-weighted vertex normals (the mesh's smooth normal field), so the
/// few folded-over triangles of a scan count as the sheet they belong to.
pub fn mesh_samples(cloud: &PointCloud, per_face: usize, seed: u64) -> Vec<SurfaceSample> {
    let mut rng = Lcg(seed);
    let p = |i: u32| Vec3::from(cloud.positions[i as usize]);
    let faces = cloud.faces.as_deref().unwrap_or(&[]);
    let mut vertex_normals = vec![Vec3::ZERO; cloud.positions.len()];
    for face in faces {
        let [a, b, c] = face.map(p);
        let weighted = (b - a).cross(c - a);
        for &i in face {
            vertex_normals[i as usize] += weighted;
        }
    }
    let mut out = Vec::new();
    for face in faces {
        let [a, b, c] = face.map(p);
        let Some(face_normal) = (b - a).cross(c - a).try_normalize() else {
            continue;
        };
        let [na, nb, nc] = face.map(|i| vertex_normals[i as usize]);
        let sample = |s: f32, t: f32| {
            let blended = na.normalize_or_zero() * (1.0 - s - t)
                + nb.normalize_or_zero() * s
                + nc.normalize_or_zero() * t;
            SurfaceSample {
                position: a + (b - a) * s + (c - a) * t,
                normal: blended.try_normalize().unwrap_or(face_normal),
            }
        };
        out.push(sample(0.0, 0.0));
        for _ in 0..per_face {
            let (mut s, mut t) = (rng.next(), rng.next());
            if s + t > 1.0 {
                (s, t) = (1.0 - s, 1.0 - t);
            }
            out.push(sample(s, t));
        }
    }
    out
}

/// Random (u, v) points on every patch, plus points on each patch's four edges; normals as
/// the builder orients the patches.
pub fn patch_samples(set: &PatchSet, per_patch: usize, seed: u64) -> Vec<SurfaceSample> {
    let mut rng = Lcg(seed);
    let mut out = Vec::new();
    // Sample normals with the orientation the builder gives the patches.
    let (oriented, _) = cas_server::dp::orient::orient_patches(set);
    for patch in &oriented.patches {
        for k in 0..per_patch {
            let (mut u, mut v) = (f64::from(rng.next()), f64::from(rng.next()));
            // One in five on an edge, where patches meet.
            match k % 10 {
                0 => u = 0.0,
                1 => u = 1.0,
                2 => v = 0.0,
                3 => v = 1.0,
                _ => {}
            }
            let Some(point) = patch.principal_at(u, v, 1e-12) else {
                continue;
            };
            out.push(SurfaceSample {
                position: point.position.as_vec3(),
                normal: point.normal.as_vec3(),
            });
        }
    }
    out
}

/// Whether `sample` lies in O(p): its orthographic projection onto τ_p falls in r_p, it is in
/// the vicinity of x_p (height above τ_p at most the rectangle's half diagonal) and on the
/// same side of the sheet (normals less than 90° apart).
pub fn in_projection_set(dp: &DpNode, sample: &SurfaceSample) -> bool {
    let d = sample.position - dp.position;
    let radius = Vec3::new(dp.half_extent[0], dp.half_extent[1], 0.0).length();
    d.dot(dp.dir_u).abs() <= dp.half_extent[0]
        && d.dot(dp.dir_v).abs() <= dp.half_extent[1]
        && d.dot(dp.normal()).abs() <= radius
        && sample.normal.dot(dp.normal()) > 0.0
}

/// Indices of the samples no DP covers (uniform grid of buckets over the samples).
pub fn uncovered(dps: &[DpNode], samples: &[SurfaceSample]) -> Vec<usize> {
    let mut radii: Vec<f32> = dps
        .iter()
        .map(|d| Vec3::new(d.half_extent[0], d.half_extent[1], 0.0).length())
        .collect();
    radii.sort_by(f32::total_cmp);
    let cell = radii.get(radii.len() / 2).copied().unwrap_or(1.0).max(1e-6);
    let key = |p: Vec3| {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    };
    let mut buckets: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    for (i, s) in samples.iter().enumerate() {
        buckets.entry(key(s.position)).or_default().push(i as u32);
    }
    let mut covered = vec![false; samples.len()];
    for dp in dps {
        let r = Vec3::new(dp.half_extent[0], dp.half_extent[1], 0.0).length() * 1.5;
        let (lo, hi) = (
            key(dp.position - Vec3::splat(r)),
            key(dp.position + Vec3::splat(r)),
        );
        for x in lo.0..=hi.0 {
            for y in lo.1..=hi.1 {
                for z in lo.2..=hi.2 {
                    for &i in buckets.get(&(x, y, z)).map(Vec::as_slice).unwrap_or(&[]) {
                        let i = i as usize;
                        if !covered[i] && in_projection_set(dp, &samples[i]) {
                            covered[i] = true;
                        }
                    }
                }
            }
        }
    }
    (0..samples.len()).filter(|&i| !covered[i]).collect()
}

/// Small deterministic generator in [0, 1).
pub struct Lcg(pub u64);

impl Lcg {
    pub fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
}
