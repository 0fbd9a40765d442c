//! The QSplat reader on the five real `.qs` files of `shared/data/peers/qsplat/`: the counts the
//! README tabulates, the geometry of the decoded spheres and the bunny's leaves against its
//! source mesh (damaged files: `qsplat_read_errors.rs`).

use std::path::{Path, PathBuf};

use cas_bench::qsplat::{QsCounts, QsModel};
use glam::Vec3;

fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/peers/qsplat");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "note: {} is missing; QSplat data tests skipped",
            dir.display()
        );
        None
    }
}

fn read(name: &str) -> Option<Vec<u8>> {
    let path = data_dir()?.join(format!("{name}.qs"));
    Some(std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
}

/// The README's table: nodes incl. root, leaves, interior, 2/3/4-child interior (root left
/// out), groups with offset, leaf-only groups, depth, file bytes, colour.
const TABLE: [(&str, QsCounts, usize, bool); 5] = [
    (
        "bunny",
        counts(51612, 34834, 16778, [5018, 5465, 6294], 5620, 11158, 10),
        228964,
        false,
    ),
    (
        "armadillo",
        counts(64695, 43243, 21452, [6730, 7654, 7067], 7361, 14091, 11),
        288260,
        false,
    ),
    (
        "venus",
        counts(74654, 50002, 24652, [7612, 8731, 8308], 8377, 16275, 11),
        332160,
        false,
    ),
    (
        "horse",
        counts(72328, 48485, 23843, [7472, 8101, 8269], 8161, 15682, 10),
        321992,
        false,
    ),
    (
        "laurana",
        counts(37579, 25126, 12453, [3936, 4362, 4154], 4271, 8182, 10),
        242592,
        true,
    ),
];

const fn counts(
    nodes: usize,
    leaves: usize,
    interior: usize,
    interior_by_children: [usize; 3],
    groups_with_offset: usize,
    leaf_only_groups: usize,
    depth: u32,
) -> QsCounts {
    QsCounts {
        nodes,
        records: nodes - 1,
        leaves,
        interior,
        interior_by_children,
        groups_with_offset,
        leaf_only_groups,
        depth,
    }
}

#[test]
fn counts_match_the_readme_table() {
    for (name, expected, file_bytes, color) in TABLE {
        let Some(bytes) = read(name) else { return };
        let model = QsModel::parse(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        let c = model.counts();
        assert_eq!(c, expected, "{name}");
        assert_eq!(model.has_color(), color, "{name}");
        assert_eq!(model.root().child_count, 4, "{name}");
        // size = 40 + records × (4 | 6) + 4 × groups with offset, with no padding here.
        assert_eq!(bytes.len(), file_bytes, "{name}");
        let identity = 40 + c.records * model.record_bytes() + 4 * c.groups_with_offset;
        assert_eq!(identity, file_bytes, "{name}");
        assert_eq!(model.padding_bytes(), 0, "{name}");
        assert_eq!(model.tree_bytes(), file_bytes, "{name}");
        // The groups tile the file: their bytes plus the header are the whole tree.
        let groups: usize = model.nodes().iter().map(|n| n.group_bytes as usize).sum();
        assert_eq!(40 + groups, file_bytes, "{name}");
        // Every node's children come right after the nodes before them (breadth first).
        let mut next = 1;
        for n in model.nodes().iter().filter(|n| !n.is_leaf()) {
            assert_eq!(n.first_child as usize, next, "{name}");
            next += usize::from(n.child_count);
        }
        assert!(model.comments().is_empty());
        if color {
            // laurana's source colours are all grey 153 (checked in its PLY): 565 keeps
            // R5 = 19, G6 = 38, B5 = 19, which decode with repeated top bits to (156, 154, 156),
            // the colour of 2/3 of the leaves. The rest, and the interior nodes, come out as
            // darker greys (the writer's integer means), still R = B.
            let records = &model.nodes()[1..];
            let grey = |c: [u8; 3]| c[0] == c[2] && c[0].abs_diff(c[1]) <= 6;
            assert!(records.iter().all(|n| n.color.is_some_and(grey)));
            let leaves_153 = records
                .iter()
                .filter(|n| n.is_leaf() && n.color == Some([156, 154, 156]))
                .count();
            assert!(
                leaves_153 * 3 > c.leaves * 2 - 100,
                "{leaves_153} of {}",
                c.leaves
            );
        }
    }
}

#[test]
fn leaf_cones_are_zero_and_normals_unit() {
    for (name, ..) in TABLE {
        let Some(bytes) = read(name) else { return };
        let Ok(model) = QsModel::parse(&bytes) else {
            panic!("{name}")
        };
        for n in model.nodes() {
            assert!((n.normal_vec().length() - 1.0).abs() < 1e-4, "{name}");
            if n.is_leaf() {
                assert_eq!(n.cone_code, 0, "{name}");
            }
        }
    }
}

/// Measured: every decoded leaf centre lies inside the root sphere. A decoded child sphere is
/// the inscribed sphere of a grid cube over the parent's cube, so it is not contained in its
/// decoded parent: the centre stays within the parent's radius (the encoder's cube covers the
/// child's true sphere, which the true parent bounds; measured ≤ 0.83 r), but the child sphere
/// pokes out of the parent by up to 0.28 of the parent radius (measured on all five files).
#[test]
fn decoded_spheres_nest_approximately() {
    for (name, ..) in TABLE {
        let Some(bytes) = read(name) else { return };
        let Ok(model) = QsModel::parse(&bytes) else {
            panic!("{name}")
        };
        let nodes = model.nodes();
        let root = model.root();
        let root_center = root.center_vec();
        let mut worst_leaf = 0.0f32;
        let mut worst_center = 0.0f32;
        let mut worst_poke = 0.0f32;
        for n in nodes.iter().filter(|n| !n.is_leaf()) {
            for c in n.children() {
                let child = &nodes[c];
                let d = child.center_vec().distance(n.center_vec());
                worst_center = worst_center.max(d / n.radius);
                worst_poke = worst_poke.max((d + child.radius - n.radius) / n.radius);
                assert!(child.radius <= n.radius * 1.000001, "{name}: child radius");
                if child.is_leaf() {
                    let out = child.center_vec().distance(root_center) / root.radius;
                    worst_leaf = worst_leaf.max(out);
                }
            }
        }
        eprintln!(
            "{name}: leaf centre / root r ≤ {worst_leaf:.4}, child centre / parent r ≤ \
             {worst_center:.4}, child poking out / parent r ≤ {worst_poke:.4}"
        );
        assert!(worst_leaf <= 1.0, "{name}: {worst_leaf}");
        assert!(worst_center <= 0.9, "{name}: {worst_center}");
        assert!(worst_poke <= 0.3, "{name}: {worst_poke}");
    }
}

/// Vertices of an OBJ file's `v x y z` lines.
fn obj_vertices(path: &Path) -> Vec<Vec3> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|rest| {
            let v: Vec<f32> = rest
                .split_whitespace()
                .take(3)
                .map(|t| t.parse().expect("OBJ coordinate"))
                .collect();
            Vec3::new(v[0], v[1], v[2])
        })
        .collect()
}

/// Nearest-point queries over a uniform grid (cells of `cell` units, searched in growing shells).
struct Grid {
    lo: Vec3,
    cell: f32,
    dims: [i32; 3],
    cells: Vec<Vec<u32>>,
    points: Vec<Vec3>,
}

impl Grid {
    fn new(points: Vec<Vec3>, cells_per_axis: i32) -> Self {
        let lo = points
            .iter()
            .fold(Vec3::splat(f32::INFINITY), |a, &p| a.min(p));
        let hi = points
            .iter()
            .fold(Vec3::splat(f32::NEG_INFINITY), |a, &p| a.max(p));
        let cell = (hi - lo).max_element() / cells_per_axis as f32;
        let dims = ((hi - lo) / cell).as_ivec3().to_array().map(|d| d + 1);
        let mut cells = vec![Vec::new(); (dims[0] * dims[1] * dims[2]) as usize];
        let mut grid = Grid {
            lo,
            cell,
            dims,
            cells: Vec::new(),
            points: Vec::new(),
        };
        for (i, &p) in points.iter().enumerate() {
            cells[grid.index(grid.cell_of(p))].push(i as u32);
        }
        grid.cells = cells;
        grid.points = points;
        grid
    }

    fn cell_of(&self, p: Vec3) -> [i32; 3] {
        let c = ((p - self.lo) / self.cell).floor().as_ivec3().to_array();
        [0, 1, 2].map(|i| c[i].clamp(0, self.dims[i] - 1))
    }

    fn index(&self, c: [i32; 3]) -> usize {
        (c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])) as usize
    }

    fn nearest_distance(&self, p: Vec3) -> f32 {
        let home = self.cell_of(p);
        let mut best = f32::INFINITY;
        let widest = self.dims[0].max(self.dims[1]).max(self.dims[2]);
        for shell in 0..=widest {
            // Points in shell k are at least (k − 1) cells away.
            if best < (shell as f32 - 1.0) * self.cell {
                break;
            }
            for dz in -shell..=shell {
                for dy in -shell..=shell {
                    for dx in -shell..=shell {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != shell {
                            continue;
                        }
                        let c = [home[0] + dx, home[1] + dy, home[2] + dz];
                        if (0..3).any(|i| c[i] < 0 || c[i] >= self.dims[i]) {
                            continue;
                        }
                        for &j in &self.cells[self.index(c)] {
                            best = best.min(self.points[j as usize].distance(p));
                        }
                    }
                }
            }
        }
        best
    }
}

/// README: the median distance from a decoded leaf centre to the nearest input vertex is
/// about 0.05–0.09 % of the bbox diagonal (maximum about 1.9 % on the bunny).
#[test]
fn bunny_leaves_lie_on_the_source_mesh() {
    let Some(bytes) = read("bunny") else { return };
    let mesh = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/meshes/bunny.obj");
    if !mesh.is_file() {
        eprintln!("note: {} is missing; skipped", mesh.display());
        return;
    }
    let model = QsModel::parse(&bytes).unwrap();
    let vertices = obj_vertices(&mesh);
    assert_eq!(vertices.len(), 35947);
    let lo = vertices
        .iter()
        .fold(Vec3::splat(f32::INFINITY), |a, &p| a.min(p));
    let hi = vertices
        .iter()
        .fold(Vec3::splat(f32::NEG_INFINITY), |a, &p| a.max(p));
    let diagonal = (hi - lo).length();
    let grid = Grid::new(vertices, 64);
    let mut distances: Vec<f32> = model
        .nodes()
        .iter()
        .filter(|n| n.is_leaf())
        .step_by(3)
        .map(|n| grid.nearest_distance(n.center_vec()) / diagonal)
        .collect();
    distances.sort_by(f32::total_cmp);
    let median = distances[distances.len() / 2];
    let max = distances[distances.len() - 1];
    eprintln!(
        "bunny: median {:.4} %, max {:.3} % of the diagonal",
        median * 100.0,
        max * 100.0
    );
    assert!(median < 0.001, "median {median}");
    assert!(max < 0.025, "max {max}");
}
