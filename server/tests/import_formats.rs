//! Each reader on small files written byte by byte in the test: PCD in its three encodings,
//! PLY in ASCII and big-endian binary, OBJ, OFF variants and XYZ columns; plus the errors
//! (unknown extension, bad indices, truncation) and the NaN policy.

#[path = "import_support.rs"]
mod support;

use cas_server::import::{
    ImportError, ImportOptions, PointCloud, import_paths, import_paths_with_report,
};
use support::*;

fn read(bytes: &[u8], suffix: &str) -> Result<PointCloud, ImportError> {
    let file = temp_file(bytes, suffix);
    import_paths(
        &[file.path().to_path_buf()],
        &ImportOptions {
            compute_normals: false,
            ..ImportOptions::default()
        },
    )
}

fn malformed(bytes: &[u8], suffix: &str) -> String {
    match read(bytes, suffix) {
        Err(ImportError::Malformed { message, .. }) => message,
        other => panic!("expected Malformed, got {other:?}"),
    }
}

/// Positions back in world coordinates (f64), for comparison with what was written.
fn world_points(cloud: &PointCloud) -> Vec<[f64; 3]> {
    cloud
        .positions
        .iter()
        .map(|&p| world(cloud.offset, p))
        .collect()
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    (0..3).all(|i| (a[i] - b[i]).abs() < 1e-5)
}

// ---- PCD ----------------------------------------------------------------------------------

/// Three points with x y z, a packed float rgb and a normal; the third is NaN (organised
/// clouds mark missing samples so).
const PCD_POINTS: [([f32; 3], u32, [f32; 3]); 3] = [
    ([1.0, 2.0, 3.0], 0x00ff_8000, [0.0, 0.0, 1.0]),
    ([-1.0, 0.5, 2.0], 0x0000_40c0, [0.0, 1.0, 0.0]),
    ([f32::NAN, f32::NAN, f32::NAN], 0, [0.0, 0.0, 1.0]),
];

fn pcd_header(data: &str) -> String {
    format!(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb normal_x normal_y normal_z\nSIZE 4 4 4 4 4 4 4\n\
         TYPE F F F F F F F\nCOUNT 1 1 1 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA {data}\n"
    )
}

/// Field values of one point in file order, as raw little-endian words.
fn pcd_words(p: &([f32; 3], u32, [f32; 3])) -> [u32; 7] {
    let (xyz, rgb, n) = p;
    [
        xyz[0].to_bits(),
        xyz[1].to_bits(),
        xyz[2].to_bits(),
        *rgb,
        n[0].to_bits(),
        n[1].to_bits(),
        n[2].to_bits(),
    ]
}

fn check_pcd(cloud: &PointCloud) {
    assert_eq!(cloud.positions.len(), 2, "the NaN point is dropped");
    let w = world_points(cloud);
    assert!(
        close(w[0], [1.0, 2.0, 3.0]) && close(w[1], [-1.0, 0.5, 2.0]),
        "{w:?}"
    );
    assert_eq!(
        cloud.colors.as_deref(),
        Some(&[[255, 128, 0], [0, 64, 192]][..])
    );
    assert_eq!(cloud.normals, vec![[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]);
}

#[test]
fn pcd_ascii_binary_and_compressed_agree() {
    // ASCII: rgb is the packed word reinterpreted as a float, printed exactly.
    let mut ascii = pcd_header("ascii");
    for p in &PCD_POINTS {
        let (xyz, rgb, n) = p;
        let rgb_float = f32::from_bits(*rgb);
        ascii += &format!(
            "{} {} {} {rgb_float:e} {} {} {}\n",
            xyz[0], xyz[1], xyz[2], n[0], n[1], n[2]
        );
    }
    check_pcd(&read(ascii.as_bytes(), ".pcd").unwrap());

    let mut binary = pcd_header("binary").into_bytes();
    for p in &PCD_POINTS {
        binary.extend(pcd_words(p).iter().flat_map(|w| w.to_le_bytes()));
    }
    check_pcd(&read(&binary, ".pcd").unwrap());

    // binary_compressed: column-major fields, LZF, behind two size words.
    let mut columns = Vec::new();
    for field in 0..7 {
        for p in &PCD_POINTS {
            columns.extend(pcd_words(p)[field].to_le_bytes());
        }
    }
    let packed = lzf::compress(&columns).unwrap();
    let mut compressed = pcd_header("binary_compressed").into_bytes();
    compressed.extend((packed.len() as u32).to_le_bytes());
    compressed.extend((columns.len() as u32).to_le_bytes());
    compressed.extend(&packed);
    let (cloud, report) = {
        let file = temp_file(&compressed, ".pcd");
        let opts = ImportOptions {
            compute_normals: false,
            ..ImportOptions::default()
        };
        import_paths_with_report(&[file.path().to_path_buf()], &opts).unwrap()
    };
    check_pcd(&cloud);
    assert_eq!(report.merge.dropped_points, 1);

    // Truncations name where the data stopped.
    let message = malformed(&binary[..binary.len() - 10], ".pcd");
    assert!(message.contains("inside point 2 of 3"), "{message}");
    let message = malformed(&compressed[..compressed.len() - 3], ".pcd");
    assert!(message.contains("binary_compressed data ends"), "{message}");
    let mut lying = compressed.clone();
    let at = pcd_header("binary_compressed").len() + 4;
    lying[at..at + 4].copy_from_slice(&1_000_000u32.to_le_bytes());
    assert!(malformed(&lying, ".pcd").contains("header implies 84"));
    let message = malformed(&ascii.as_bytes()[..ascii.len() - 12], ".pcd");
    assert!(
        message.contains("point 2") && message.contains("line"),
        "{message}"
    );
}

// ---- PLY ----------------------------------------------------------------------------------

const PLY_HEADER: &str = "ply\nformat FORMAT 1.0\ncomment test\nelement vertex 4\nproperty double x\n\
property double y\nproperty double z\nproperty float red\nproperty float green\nproperty float blue\n\
element face 1\nproperty list ushort uint vertex_indices\nproperty uchar flags\nend_header\n";

const PLY_VERTICES: [[f64; 6]; 4] = [
    [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
    [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
    [1.0, 1.0, 0.0, 0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0, 0.5, 0.5, 0.5],
];

fn ply_big_endian(quad: [u32; 4]) -> Vec<u8> {
    let mut bytes = PLY_HEADER
        .replace("FORMAT", "binary_big_endian")
        .into_bytes();
    for v in &PLY_VERTICES {
        bytes.extend(v[..3].iter().flat_map(|c| c.to_be_bytes()));
        bytes.extend(v[3..].iter().flat_map(|c| (*c as f32).to_be_bytes()));
    }
    bytes.extend(4u16.to_be_bytes());
    bytes.extend(quad.iter().flat_map(|i| i.to_be_bytes()));
    bytes.push(7);
    bytes
}

fn check_ply_quad(cloud: &PointCloud) {
    let w = world_points(cloud);
    assert!(close(w[2], [1.0, 1.0, 0.0]), "{w:?}");
    assert_eq!(
        cloud.faces.as_deref(),
        Some(&[[0, 1, 2], [0, 2, 3]][..]),
        "quad fan-triangulated"
    );
    let colors = cloud.colors.as_ref().expect("colours");
    assert_eq!(colors[0], [255, 0, 0]);
    assert_eq!(colors[3], [128, 128, 128]);
}

#[test]
fn ply_ascii_and_big_endian_read_the_same_mesh() {
    let mut ascii = PLY_HEADER.replace("FORMAT", "ascii");
    for v in &PLY_VERTICES {
        ascii += &format!("{} {} {} {} {} {}\n", v[0], v[1], v[2], v[3], v[4], v[5]);
    }
    ascii += "4 0 1 2 3 7\n";
    check_ply_quad(&read(ascii.as_bytes(), ".ply").unwrap());
    let binary = ply_big_endian([0, 1, 2, 3]);
    check_ply_quad(&read(&binary, ".ply").unwrap());

    // Normals are computed for the mesh (face normals here: the quad faces +z).
    let file = temp_file(&binary, ".ply");
    let with_normals =
        import_paths(&[file.path().to_path_buf()], &ImportOptions::default()).unwrap();
    assert!(
        with_normals
            .normals
            .iter()
            .all(|n| (n[2] - 1.0).abs() < 1e-6),
        "{:?}",
        with_normals.normals
    );

    let message = malformed(&binary[..binary.len() - 3], ".ply");
    assert!(message.contains("element face, row 0 of 1"), "{message}");
    let message = malformed(&ascii.as_bytes()[..ascii.len() - 10], ".ply");
    assert!(
        message.contains("element face, row 0 of 1") && message.contains("line"),
        "{message}"
    );
    let message = malformed(&ply_big_endian([0, 1, 2, 9]), ".ply");
    assert!(message.contains("vertex index 9 out of range"), "{message}");
    assert!(
        malformed(
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n",
            ".ply"
        )
        .contains("end_header")
    );
    assert!(malformed(b"PLY?", ".ply").contains("not a PLY file"));
}

/// Headers that do not describe their bodies are errors, not garbage points.
#[test]
fn mis_declared_bodies_are_refused() {
    // A PCD whose ASCII body is declared binary: far more bytes than 3 binary points take.
    let mut ascii_as_binary = pcd_header("binary");
    for p in &PCD_POINTS[..2] {
        let (xyz, _, n) = p;
        ascii_as_binary += &format!(
            "{} {} {} 1.5e-38 {} {} {}\n",
            xyz[0], xyz[1], xyz[2], n[0], n[1], n[2]
        );
    }
    for _ in 0..4 {
        ascii_as_binary += "0.25 0.25 0.25 0 0 0 1\n";
    }
    let message = malformed(ascii_as_binary.as_bytes(), ".pcd");
    assert!(message.contains("really DATA binary"), "{message}");
    // A trailing line break after binary records is fine.
    let mut binary = pcd_header("binary").into_bytes();
    for p in &PCD_POINTS {
        binary.extend(pcd_words(p).iter().flat_map(|w| w.to_le_bytes()));
    }
    binary.push(b'\n');
    check_pcd(&read(&binary, ".pcd").unwrap());

    // A binary PLY whose vertex count is one too high: the first face is read as a vertex
    // (integer bytes as floats, far below any real coordinate).
    let mut bytes = PLY_HEADER
        .replace("FORMAT", "binary_little_endian")
        .replace("element vertex 4", "element vertex 5")
        .into_bytes();
    for v in &PLY_VERTICES {
        bytes.extend(v[..3].iter().flat_map(|c| c.to_le_bytes()));
        bytes.extend(v[3..].iter().flat_map(|c| (*c as f32).to_le_bytes()));
    }
    for _ in 0..3 {
        bytes.extend(4u16.to_le_bytes());
        bytes.extend([0u32, 1, 2, 3].iter().flat_map(|i| i.to_le_bytes()));
        bytes.push(7);
    }
    let message = match read(&bytes, ".ply") {
        Err(ImportError::Malformed { message, .. }) => message,
        other => panic!("expected Malformed, got {other:?}"),
    };
    assert!(message.contains("out of range"), "{message}");
    // The same on a real file, where the faces happen to realign after the misread vertex
    // and every index stays in range: the misread vertex is caught by its coordinates.
    let horse =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/meshes/horse.ply");
    if let Ok(real) = std::fs::read(&horse) {
        let header_end = real.windows(10).position(|w| w == b"end_header").unwrap();
        let header = String::from_utf8_lossy(&real[..header_end]).into_owned();
        let spoiled = header.replace("element vertex 48485", "element vertex 48486");
        let mut bytes = spoiled.into_bytes();
        bytes.extend_from_slice(&real[header_end..]);
        let message = malformed(&bytes, ".ply");
        assert!(
            message.contains("point 48485") && message.contains("below any real value"),
            "{message}"
        );
    }
    // A count one too low leaves bytes after the last element.
    let mut short = PLY_HEADER.replace("FORMAT", "ascii");
    for v in &PLY_VERTICES {
        short += &format!("{} {} {} {} {} {}\n", v[0], v[1], v[2], v[3], v[4], v[5]);
    }
    short += "4 0 1 2 3 7\n4 0 1 2 3 7\n";
    let message = malformed(short.as_bytes(), ".ply");
    assert!(
        message.contains("goes on after the last element"),
        "{message}"
    );
}

// ---- OBJ, OFF, XYZ ------------------------------------------------------------------------

#[test]
fn obj_polygons_negative_indices_and_normals() {
    let obj = "# comment\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\n\
               f 1//1 2//1 3//1 4//1\nf -4 -2 -1\nusemtl x\n";
    let cloud = read(obj.as_bytes(), ".obj").unwrap();
    assert_eq!(
        cloud.faces.as_deref(),
        Some(&[[0, 1, 2], [0, 2, 3], [0, 2, 3]][..])
    );
    // Every vertex got the corner normal, so the file normals are kept.
    assert_eq!(cloud.normals, vec![[0.0, 0.0, 1.0]; 4]);
    let message = malformed(b"v 0 0 0\nv 1 0 0\nf 1 2 3\n", ".obj");
    assert!(
        message.contains("vertex index 3 at line 3 is out of range"),
        "{message}"
    );
    assert!(malformed(b"v 0 0 zero\n", ".obj").contains("line 1"));
}

#[test]
fn off_variants() {
    let off = "OFF\n# a square\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    let cloud = read(off.as_bytes(), ".off").unwrap();
    assert_eq!(cloud.faces.as_ref().map(Vec::len), Some(2));
    let coff = "COFF 3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2\n";
    let cloud = read(coff.as_bytes(), ".off").unwrap();
    assert_eq!(
        cloud.colors.as_deref(),
        Some(&[[255, 0, 0], [0, 255, 0], [0, 0, 255]][..])
    );
    let noff = "NOFF\n3 0 0\n0 0 0 0 0 2\n1 0 0 0 0 1\n0 1 0 0 0 1\n";
    let cloud = read(noff.as_bytes(), ".off").unwrap();
    assert_eq!(
        cloud.normals,
        vec![[0.0, 0.0, 1.0]; 3],
        "file normals normalised"
    );
    assert!(
        malformed(b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n", ".off")
            .contains("vertex index 5 out of range")
    );
    assert!(
        malformed(b"OFF\n3 1 0\n0 0 0\n1 0 0\n", ".off").contains("file ends at vertex 2 of 3")
    );
    assert!(malformed(b"4OFF\n", ".off").contains("unsupported OFF variant"));
}

#[test]
fn xyz_columns_and_nan_policy() {
    let plain = read(b"1 2 3\n4 5 6\n", ".xyz").unwrap();
    assert_eq!(plain.positions.len(), 2);
    assert!(plain.colors.is_none() && plain.normals.is_empty());
    let with_normals = read(b"0 0 0 0 0 1\n1,0,0,0,1,0\n", ".xyz").unwrap();
    assert_eq!(with_normals.normals, vec![[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]);
    let with_colors = read(b"0 0 0 255 0 10\n1 0 0 0 128 0\n", ".txt").unwrap();
    assert_eq!(
        with_colors.colors.as_deref(),
        Some(&[[255, 0, 10], [0, 128, 0]][..])
    );
    let nine = read(
        b"# x y z nx ny nz r g b\n0 0 0 0 0 1 1 0 0\n1 1 1 1 0 0 0 0 1\n",
        ".xyz",
    )
    .unwrap();
    assert_eq!(
        nine.colors.as_deref(),
        Some(&[[255, 0, 0], [0, 0, 255]][..])
    );
    // NaN and infinite points are dropped and counted.
    let file = temp_file(b"0 0 0\nnan 0 0\n1 inf 0\n2 2 2\n", ".xyz");
    let opts = ImportOptions {
        compute_normals: false,
        ..ImportOptions::default()
    };
    let (cloud, report) = import_paths_with_report(&[file.path().to_path_buf()], &opts).unwrap();
    assert_eq!((cloud.positions.len(), report.merge.dropped_points), (2, 2));
    assert!(malformed(b"0 0 0\n1 1\n", ".xyz").contains("line 2"));
    assert!(malformed(b"nan nan nan\n", ".xyz").contains("no points with finite coordinates"));
}

#[test]
fn unknown_extension_and_missing_file_are_clear_errors() {
    match read(b"whatever", ".stl") {
        Err(ImportError::UnknownFormat { extension, .. }) => assert_eq!(extension, "stl"),
        other => panic!("{other:?}"),
    }
    let missing = std::path::PathBuf::from("no-such-file.ply");
    assert!(matches!(
        import_paths(&[missing], &ImportOptions::default()),
        Err(ImportError::Io { .. })
    ));
    assert!(matches!(
        import_paths(&[], &ImportOptions::default()),
        Err(ImportError::NoInput)
    ));
}

/// What the importer says of an input the fuzzer found (`fuzz/regressions/import/NAME`; the
/// import target's first byte picks the extension, the rest is the file).
fn fuzz_finding(name: &str, suffix: &str) -> String {
    let path = format!(
        "{}/../fuzz/regressions/import/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let input = std::fs::read(&path).expect("a fuzz finding");
    malformed(&input[1..], suffix)
}

/// A LAS header found by fuzzing (`fuzz/regressions/import/`): 251 bytes that declare
/// records of tens of kilobytes, which the reader once sized a 17 GB batch for.
#[test]
fn a_las_header_larger_than_its_file_is_refused_before_reading() {
    let message = fuzz_finding("las-huge-allocation", ".las");
    assert!(
        message.contains("more than the") && message.contains("file holds"),
        "{message}"
    );
}

/// A LAZ file found by fuzzing whose chunk table claims billions of chunks, which `laz` once
/// allocated a 45 GB table for.
#[test]
fn a_laz_chunk_table_larger_than_its_file_is_refused() {
    let message = fuzz_finding("laz-chunk-count", ".laz");
    assert!(message.contains("chunk table claims"), "{message}");
}

/// A LAS file found by fuzzing whose scale makes coordinates of ~1e300: finite in f64, they
/// once became infinite model coordinates.
#[test]
fn coordinates_beyond_f32_are_refused() {
    let message = fuzz_finding("las-coordinates-beyond-f32", ".las");
    assert!(message.contains("more than model coordinates"), "{message}");
    // The same in a text format.
    let message = malformed(b"0 0 0\n1e300 0 0\n", ".xyz");
    assert!(message.contains("more than model coordinates"), "{message}");
}

/// A LAZ file found by fuzzing whose LASzip record lists no items: the `laz` crate panicked
/// on it.
#[test]
fn a_laszip_record_without_items_is_refused() {
    let message = fuzz_finding("laz-no-items", ".laz");
    assert!(message.contains("lists no compressed items"), "{message}");
}

/// A LAZ file found by fuzzing whose corrupt chunk made the `laz` decoder index past a
/// table: the panic is contained and reported as the file's error.
#[test]
fn a_laz_decoder_panic_is_the_files_error() {
    let message = fuzz_finding("laz-corrupt-chunk", ".laz");
    assert!(
        message.contains("LAZ decoder failed on corrupt data"),
        "{message}"
    );
}

/// A LAZ file found by fuzzing with an extended VLR claiming ~6e17 bytes, which `las` once
/// sized a buffer for.
#[test]
fn an_extended_vlr_larger_than_its_file_is_refused() {
    let message = fuzz_finding("evlr-huge-length", ".laz");
    assert!(message.contains("extended VLR"), "{message}");
}
