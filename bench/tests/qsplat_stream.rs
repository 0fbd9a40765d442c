//! Streaming QSplat for one view: the back-face cone rule on a hand-made file, then the byte
//! counts of views of the real files (far vs near, looking away, repeated and nearby views,
//! the whole tree, front vs back), and the table of bytes per view the report quotes.

use std::path::{Path, PathBuf};

use cas_bench::qsplat::stream::{DEFAULT_THRESHOLD_PX, framing_camera};
use cas_bench::qsplat::{QsModel, QsRules, QsStream, QsUpdate};
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use glam::Vec3;

const VIEWPORT_PX: [u32; 2] = [1024, 1024];

fn model(name: &str) -> Option<QsModel> {
    let dir: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/peers/qsplat");
    if !dir.is_dir() {
        eprintln!(
            "note: {} is missing; QSplat stream tests skipped",
            dir.display()
        );
        return None;
    }
    Some(QsModel::open(dir.join(format!("{name}.qs"))).unwrap_or_else(|e| panic!("{name}: {e}")))
}

/// The test frame: leaf-centre box centre and half diagonal, a camera `d` radii away along
/// `direction`.
fn view(m: &QsModel, d: f32, direction: Vec3) -> ViewGeometry {
    let (center, radius) = m.frame();
    ViewGeometry::new(&framing_camera(center, radius, d, direction), VIEWPORT_PX)
}

/// A three-leaf file: root (origin, r = 1) → [A: interior, cone 3; B: leaf], A → two leaves.
/// Every sphere code is the last codebook entry (the parent's own sphere) and every leaf
/// normal is the +Z bin next to the axis.
fn tiny_file() -> Vec<u8> {
    let whole_parent = 7620u16 << 3;
    let plus_z = (4 * 2704 + 25 * 52 + 25) << 2;
    let record = |flags: u16, normal: u16| {
        let mut r = (whole_parent | flags).to_be_bytes().to_vec();
        r.extend_from_slice(&normal.to_be_bytes());
        r
    };
    let mut f = b"QSplat11".to_vec();
    for v in [60i32, 3, 0] {
        f.extend_from_slice(&v.to_be_bytes());
    }
    for v in [0.0f32, 0.0, 0.0, 1.0] {
        f.extend_from_slice(&v.to_be_bytes());
    }
    f.extend_from_slice(&2i32.to_be_bytes());
    // Root group at 40: offset word (to A's group at 52), A (2 children), B (leaf).
    f.extend_from_slice(&12i32.to_be_bytes());
    f.extend(record(1, plus_z | 3));
    f.extend(record(0, plus_z));
    // A's group: two leaves, no offset word.
    f.extend(record(0, plus_z));
    f.extend(record(0, plus_z));
    f
}

fn tiny_view(angle_deg: f32) -> ViewGeometry {
    let a = angle_deg.to_radians();
    let camera = framing_camera(Vec3::ZERO, 1.0, 1000.0, Vec3::new(a.sin(), 0.0, a.cos()));
    ViewGeometry::new(&camera, VIEWPORT_PX)
}

#[test]
fn cone_rule_on_a_hand_made_file() {
    let m = QsModel::parse(&tiny_file()).unwrap();
    assert_eq!(m.tree_bytes(), 60);
    assert_eq!(m.startup_bytes(), 52);
    // Facing the normals, everything refines at threshold 0 and all three leaves draw.
    let u = m.bytes_for_view(&tiny_view(0.0), 0.0);
    assert_eq!(
        (u.new_bytes, u.groups_fetched, u.nodes_fetched, u.cut_nodes),
        (60, 2, 4, 3)
    );
    // A coarse threshold draws A and B and fetches only the startup.
    let u = m.bytes_for_view(&tiny_view(0.0), 1e9);
    assert_eq!((u.new_bytes, u.cut_nodes), (52, 2));
    // Leaves have c = 0: culled once the eye is more than ~90° + asin(1/16) + r/d ≈ 93.6°
    // from the normal (the bin's normal is 1.2° off +Z, away from this camera).
    let u = m.bytes_for_view(&tiny_view(92.0), 0.0);
    assert_eq!(u.backface_culled, 0);
    // Not culled, but facing away (n·e < 0): the viewer does not draw it.
    assert_eq!(u.cut_nodes, 0);
    let u = m.bytes_for_view(&tiny_view(95.0), 0.0);
    assert_eq!(u.backface_culled, 3);
    // A (cone 3) is never culled, so its group is still fetched.
    assert_eq!(u.new_bytes, 60);
    let off = QsRules {
        backface_cull: false,
        ..QsRules::default()
    };
    let u = QsStream::with_rules(&m, off).update(&tiny_view(180.0), 0.0);
    assert_eq!((u.backface_culled, u.cut_nodes), (0, 3));
}

#[test]
fn far_views_fetch_only_the_top_levels() {
    let Some(m) = model("bunny") else { return };
    let mut far = QsStream::new(&m);
    let far_update = far.update(&view(&m, 48.0, Vec3::Z), DEFAULT_THRESHOLD_PX);
    let near = m.bytes_for_view(&view(&m, 1.5, Vec3::Z), DEFAULT_THRESHOLD_PX);
    assert!(far_update.new_bytes > m.startup_bytes() as u64);
    assert!(
        far_update.new_bytes * 5 < near.new_bytes,
        "{far_update:?} vs {near:?}"
    );
    assert!(far_update.cut_nodes < near.cut_nodes);
    let deepest_held = (0..m.nodes().len())
        .filter(|&i| far.holds_group(i))
        .map(|i| m.nodes()[i].depth)
        .max()
        .unwrap();
    eprintln!(
        "bunny d=48: {} B, groups owned by depths ≤ {deepest_held} of {}",
        far_update.new_bytes,
        m.counts().depth
    );
    assert!(
        deepest_held + 3 < m.counts().depth,
        "deepest group owner at depth {deepest_held}"
    );
}

#[test]
fn looking_away_costs_only_the_startup() {
    let Some(m) = model("armadillo") else { return };
    let (center, radius) = m.frame();
    let mut camera: Camera = framing_camera(center, radius, 4.0, Vec3::Z);
    camera.target = (center + Vec3::Z * 100.0 * radius).to_array();
    let u = m.bytes_for_view(
        &ViewGeometry::new(&camera, VIEWPORT_PX),
        DEFAULT_THRESHOLD_PX,
    );
    assert_eq!(u.new_bytes, m.startup_bytes() as u64);
    assert_eq!(u.new_bytes, 40 + 4 + 4 * 4);
    assert_eq!((u.groups_fetched, u.nodes_fetched, u.cut_nodes), (1, 4, 0));
    assert_eq!(u.frustum_culled, 4);
}

#[test]
fn repeated_and_nearby_views_pay_only_the_difference() {
    let Some(m) = model("venus") else { return };
    // At d = 12 the tree is far from fully refined (closer than ~4 radii a 1024² view already
    // reaches the leaves of everything it sees), so steps change the cut.
    let turned = Vec3::new(0.087, 0.0, 0.996);
    let mut s = QsStream::new(&m);
    let first = s.update(&view(&m, 12.0, Vec3::Z), DEFAULT_THRESHOLD_PX);
    assert_eq!(first.total_bytes, first.new_bytes);
    let again = s.update(&view(&m, 12.0, Vec3::Z), DEFAULT_THRESHOLD_PX);
    assert_eq!(
        (again.new_bytes, again.groups_fetched, again.nodes_fetched),
        (0, 0, 0)
    );
    assert_eq!(again.cut_nodes, first.cut_nodes);
    assert_eq!(again.total_bytes, first.total_bytes);
    // A 5° step around the model, then a 10 % step closer.
    let step = s.update(&view(&m, 12.0, turned), DEFAULT_THRESHOLD_PX);
    let closer = s.update(&view(&m, 10.8, turned), DEFAULT_THRESHOLD_PX);
    let scratch = m.bytes_for_view(&view(&m, 10.8, turned), DEFAULT_THRESHOLD_PX);
    eprintln!(
        "venus d=12: {} B; 5° step +{} B; 10 % closer +{} B; that view from scratch {} B",
        first.new_bytes, step.new_bytes, closer.new_bytes, scratch.new_bytes
    );
    assert!(step.new_bytes > 0 && step.new_bytes * 4 < first.new_bytes);
    assert!(closer.new_bytes > 0 && closer.new_bytes * 2 < scratch.new_bytes);
    assert_eq!(closer.total_bytes, s.total_bytes());
    assert_eq!(
        s.total_bytes(),
        first.new_bytes + step.new_bytes + closer.new_bytes
    );
    s.reset();
    assert_eq!(s.total_bytes(), 0);
    let after_reset = s.update(&view(&m, 12.0, Vec3::Z), DEFAULT_THRESHOLD_PX);
    assert_eq!(after_reset, first);
}

#[test]
fn the_whole_tree_is_the_file_minus_padding() {
    let none = QsRules {
        frustum_cull: false,
        backface_cull: false,
        viewer_shortcuts: false,
    };
    for name in ["bunny", "laurana"] {
        let Some(m) = model(name) else { return };
        let u = QsStream::with_rules(&m, none).update(&view(&m, 4.0, Vec3::Z), 0.0);
        assert_eq!(
            u.new_bytes as usize,
            m.file_bytes() - m.padding_bytes(),
            "{name}"
        );
        assert_eq!(u.new_bytes as usize, m.tree_bytes(), "{name}");
        assert_eq!(u.groups_fetched, m.counts().interior, "{name}");
        assert_eq!(u.nodes_fetched, m.counts().records, "{name}");
        assert_eq!(u.cut_nodes, m.counts().leaves, "{name}");
    }
}

#[test]
fn back_faces_are_culled() {
    let Some(m) = model("bunny") else { return };
    let front = m.bytes_for_view(&view(&m, 3.0, Vec3::Z), DEFAULT_THRESHOLD_PX);
    let back = m.bytes_for_view(&view(&m, 3.0, -Vec3::Z), DEFAULT_THRESHOLD_PX);
    let off = QsRules {
        backface_cull: false,
        ..QsRules::default()
    };
    let both = QsStream::with_rules(&m, off).update(&view(&m, 3.0, Vec3::Z), DEFAULT_THRESHOLD_PX);
    eprintln!("bunny d=3: front {front:?}\n  back {back:?}\n  no back-face culling {both:?}");
    assert!(front.backface_culled > 0 && back.backface_culled > 0);
    assert_ne!(front.cut_nodes, back.cut_nodes);
    // Without the cone test the far side is fetched too, and drawn (every end node counts).
    assert!(both.new_bytes > front.new_bytes && both.new_bytes > back.new_bytes);
    assert!(both.cut_nodes > front.cut_nodes && both.cut_nodes > back.cut_nodes);
}

fn row(m: &QsModel, d: f32, rules: QsRules) -> QsUpdate {
    QsStream::with_rules(m, rules).update(&view(m, d, Vec3::Z), DEFAULT_THRESHOLD_PX)
}

/// Bytes from scratch per view (1024², 4 px), printed for the report; checks only that bytes
/// fall with distance once the model is wholly in view (at 1.5 radii part of it is outside the
/// 45° frustum) and that the viewer's shortcuts stay within a factor of the plain rules.
#[test]
fn bytes_per_view_table() {
    let shortcuts = QsRules {
        viewer_shortcuts: true,
        ..QsRules::default()
    };
    for name in ["bunny", "armadillo", "venus"] {
        let Some(m) = model(name) else { return };
        let mut last = u64::MAX;
        for d in [1.5f32, 4.0, 12.0, 24.0, 48.0] {
            let plain = row(&m, d, QsRules::default());
            let fast = row(&m, d, shortcuts);
            eprintln!(
                "{name:9} d={d:4}: {:7} B ({:5.1} % of {}), {:5} groups, {:6} cut | viewer \
                 shortcuts {:7} B, {:6} cut",
                plain.new_bytes,
                100.0 * plain.new_bytes as f64 / m.tree_bytes() as f64,
                m.tree_bytes(),
                plain.groups_fetched,
                plain.cut_nodes,
                fast.new_bytes,
                fast.cut_nodes
            );
            if d > 2.0 {
                assert!(plain.new_bytes <= last, "{name} d={d}");
                last = plain.new_bytes;
            }
            assert!(fast.new_bytes * 3 > plain.new_bytes && fast.new_bytes < plain.new_bytes * 3);
        }
    }
}
