//! Stanford `.conf` alignment files: `bmesh FILE tx ty tz qx qy qz qw` (or `mesh`) lines name
//! scans relative to the conf file's folder, each with the rigid transform that places it in
//! the common frame. The quaternion (w last) as stored rotates the common frame into the scan's,
//! so a scan is placed with its inverse: p_world = R(q)ᵀ·p_scan + t. (Checked on the Stanford
//! bunny: every scan then lies within 0.6–0.7 mm RMS of the zippered mesh; with R(q) instead,
//! 3–13 cm.) `camera` lines are ignored. Scans come from a range scanner looking down its own
//! −z axis, so each scan's estimated normals are oriented toward R(q)ᵀ·ẑ, back to its scanner.

use std::path::Path;

use crate::normals::Orientation;

use super::ImportError;
use super::raw::RawCloud;
use super::text::{Lines, malformed, parse_f64s, read_file};

/// Reads a `.conf` file and every scan it lists (one raw cloud per scan, already transformed).
pub(crate) fn read(
    path: &Path,
    read_scan: &dyn Fn(&Path) -> Result<RawCloud, ImportError>,
) -> Result<Vec<RawCloud>, ImportError> {
    let data = read_file(path)?;
    let folder = path.parent().unwrap_or(Path::new("."));
    let mut scans = Vec::new();
    let mut lines = Lines::new(&data);
    while let Some(line) = lines.next_line(path)? {
        let line_no = lines.line_no();
        let fields: Vec<&str> = line.split_ascii_whitespace().collect();
        match fields.as_slice() {
            [] | ["camera", ..] => {}
            [first, ..] if first.starts_with('#') => {}
            ["bmesh" | "mesh", file, numbers @ ..] => {
                let v = parse_f64s::<7>(path, numbers, "tx ty tz qx qy qz qw", line_no)?;
                // The conjugate quaternion gives R(q)ᵀ, the scan-to-common rotation.
                let rotation = rotation_from_quaternion([-v[3], -v[4], -v[5], v[6]])
                    .ok_or_else(|| malformed(path, format!("zero quaternion at line {line_no}")))?;
                let mut scan = read_scan(&folder.join(file))?;
                transform(&mut scan, &rotation, [v[0], v[1], v[2]]);
                let toward_scanner =
                    [rotation[0][2], rotation[1][2], rotation[2][2]].map(|c| c as f32);
                scan.orientation_runs =
                    vec![(scan.positions.len(), Orientation::Toward(toward_scanner))];
                scans.push(scan);
            }
            _ => {
                return Err(malformed(
                    path,
                    format!(
                        "expected \"bmesh FILE tx ty tz qx qy qz qw\" or \"camera ...\" at line {line_no}, found {line:?}"
                    ),
                ));
            }
        }
    }
    if scans.is_empty() {
        return Err(malformed(path, "no bmesh lines: the file lists no scans"));
    }
    Ok(scans)
}

/// Row-major rotation matrix of the quaternion (x, y, z, w), normalised first.
pub(crate) fn rotation_from_quaternion(q: [f64; 4]) -> Option<[[f64; 3]; 3]> {
    let len = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if !(len > 1e-12) {
        return None;
    }
    let [x, y, z, w] = q.map(|c| c / len);
    Some([
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ])
}

/// Applies p ← R·p + t to positions (in f64) and n ← R·n to file normals.
fn transform(scan: &mut RawCloud, r: &[[f64; 3]; 3], t: [f64; 3]) {
    let rotate = |p: [f64; 3]| [0, 1, 2].map(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2]);
    for p in &mut scan.positions {
        let q = rotate(*p);
        *p = [q[0] + t[0], q[1] + t[1], q[2] + t[2]];
    }
    if let Some(normals) = &mut scan.normals {
        for n in normals.iter_mut() {
            *n = rotate(n.map(f64::from)).map(|c| c as f32);
        }
    }
}
