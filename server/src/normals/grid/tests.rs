//! Grid search against brute force.

use super::*;

/// Brute-force k nearest (self included), as distances, for comparison.
fn brute(points: &[[f32; 3]], q: [f32; 3], k: usize) -> Vec<f32> {
    let mut d: Vec<f32> = points
        .iter()
        .map(|p| (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f32>())
        .collect();
    d.sort_by(f32::total_cmp);
    d.truncate(k);
    d
}

#[test]
fn grid_answers_match_brute_force() {
    // A wavy sheet plus a few far outliers, to exercise unsure and ring queries.
    let mut points: Vec<[f32; 3]> = (0..4000)
        .map(|i| {
            let (u, v) = ((i % 80) as f32 * 0.1, (i / 80) as f32 * 0.13);
            [
                u,
                v,
                (u * 1.3).sin() * 0.4 + ((i * 7919) % 13) as f32 * 1e-3,
            ]
        })
        .collect();
    points.extend([[30.0, 30.0, 5.0], [-20.0, 4.0, 0.0], [4.0, -25.0, 9.0]]);
    let k = 17;
    let grid = Grid::new(&points, k);
    let mut buffers = QueryBuffers::default();
    let mut answered = vec![None; points.len()];
    let mut unsure = Vec::new();
    for cell in 0..grid.cell_count() {
        grid.query_cell(
            cell,
            k,
            &mut buffers,
            |i, found| answered[i as usize] = Some(found.to_vec()),
            |i, why| {
                assert_eq!(why, Unsure::Wider);
                unsure.push(i)
            },
        );
    }
    let coarse = grid.coarse_levels();
    let mut isolated = 0;
    for &i in &unsure {
        let q = points[i as usize];
        answered[i as usize] = Some(match grid.query_point(q, k, &mut buffers) {
            Ok(found) => found.to_vec(),
            Err(why) => {
                assert_eq!(why, Unsure::Wider);
                isolated += 1;
                let found = grid.query_isolated(q, k, &coarse, &mut buffers);
                found
                    .expect("small cloud: the coarse levels settle it")
                    .to_vec()
            }
        });
    }
    assert!(isolated >= 3, "the outliers need the coarse levels");
    for (i, found) in answered.iter().enumerate() {
        let found = found.as_ref().expect("every point answered");
        let q = points[i];
        let got: Vec<f32> = found
            .iter()
            .map(|&j| (0..3).map(|a| (points[j as usize][a] - q[a]).powi(2)).sum())
            .collect();
        assert_eq!(got, brute(&points, q, k), "point {i}");
    }
}
