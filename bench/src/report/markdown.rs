//! report.md: how the figures were made, then per model and window a table and its plot.

use std::fmt::Write;

use super::{CurveRun, ModelRun, PathRun, RunInfo};

fn kb(bytes: u64) -> String {
    format!("{:.1}", bytes as f64 / 1000.0)
}

fn ratio(ours: u64, peer: u64) -> String {
    if peer == 0 {
        String::new()
    } else {
        format!("{:.2}", ours as f64 / peer as f64)
    }
}

fn fidelity(f: Option<crate::fidelity::Fidelity>) -> String {
    f.map_or_else(String::new, |f| {
        format!(
            "{:.1} / {:.3} / {:.2} %",
            f.psnr_db,
            f.ssim,
            100.0 * f.hole_fraction
        )
    })
}

fn frame(ms: Option<f64>, points: Option<u64>) -> String {
    match (ms, points) {
        (Some(ms), Some(points)) => format!("{ms:.0} ({:.0} K)", points as f64 / 1e3),
        _ => String::new(),
    }
}

fn curves_section(md: &mut String, curves: &[CurveRun]) {
    if curves.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Bytes against image PSNR (ours against QSplat and COPC)\n"
    );
    let _ = writeln!(
        md,
        "Each system traced over its own threshold at one distance, converging from scratch: \
         ours by refining for a viewport s times the window (exactly a split threshold of 2/s \
         px, since α¹ scales with the focal length in pixels) and drawing in the window; \
         QSplat over its projected-diameter threshold; COPC over its spacing threshold (1 M \
         point budget). *Ours at the same bytes* is ours' PSNR (interpolated in log bytes) \
         minus the peer's at each peer operating point inside our traced range; *ours' bytes \
         for the same PSNR* is the bytes at which our curve first reaches the peer's PSNR \
         (interpolated in log bytes), over the peer's (≤: our cheapest point already beats it).\n"
    );
    for c in curves {
        let peer = c.peer;
        let _ = writeln!(
            md,
            "### {} at {} radii, {}, against {peer}\n",
            c.model, c.distance, c.size
        );
        let _ = writeln!(
            md,
            "| {peer} threshold px | {peer} KB | {peer} PSNR dB | ours at the same bytes | \
             ours' bytes for the same PSNR |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|");
        let gains = crate::curve::psnr_gain_at_equal_bytes(&c.points);
        let ratios = crate::curve::bytes_ratio_at_equal_psnr(&c.points);
        let theirs = c.points.iter().filter(|p| p.system == peer);
        for ((p, (_, gain)), (_, ratio)) in theirs.zip(gains).zip(ratios) {
            let _ = writeln!(
                md,
                "| {} | {} | {:.1} | {} | {} |",
                p.threshold_px,
                kb(p.bytes),
                p.fidelity.psnr_db,
                gain.map_or("outside our range".into(), |g| format!("{g:+.2} dB")),
                ratio
            );
        }
        let _ = writeln!(
            md,
            "\n![{} curve]({})\n\nRows: [{}]({})\n",
            c.model, c.png, c.csv, c.csv
        );
    }
}

fn paths_section(md: &mut String, paths: &[PathRun]) {
    if paths.is_empty() {
        return;
    }
    let _ = writeln!(md, "## Paths: bytes per frame\n");
    let _ = writeln!(
        md,
        "Each system follows the path frame by frame keeping what it has (ours: one session, \
         the server refining its cut per frame, packed Updates, frame 0 with the startup \
         messages and the initial cut; QSplat and COPC: the groups or chunks the new view needs \
         that were not fetched before), converging at every frame. `orbit:D,N` turns once \
         around the model at D radii in N frames; `approach:F,N,K` flies straight in from F to \
         N radii; `fly:D,N` follows the orbit's circle at D radii looking 60° ahead at a point \
         0.6 radii from the centre, so the view grazes the surface ahead.\n"
    );
    let _ = writeln!(
        md,
        "| model | path | window | ours KB | peer KB | ours / peer | ours first frame KB | \
         peer first frame KB | ours largest later frame KB | peer largest later frame KB |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for p in paths {
        let (ours, peer) = crate::path::totals(&p.rows);
        let peer_bytes = |r: &crate::path::PathRow| r.qsplat_bytes.or(r.copc_bytes);
        let first = p.rows.first();
        let later_max = |f: &dyn Fn(&crate::path::PathRow) -> Option<u64>| {
            p.rows.iter().skip(1).filter_map(f).max().unwrap_or(0)
        };
        let _ = writeln!(
            md,
            "| {} | `{}` | {} | {} | {} ({}) | {} | {} | {} | {} | {} |",
            p.model,
            p.spec,
            p.size,
            kb(ours),
            peer.map_or(String::new(), kb),
            p.peer,
            peer.map_or(String::new(), |b| ratio(ours, b)),
            first.map_or(String::new(), |r| kb(r.ours_bytes)),
            first.and_then(peer_bytes).map_or(String::new(), kb),
            kb(later_max(&|r| Some(r.ours_bytes))),
            kb(later_max(&peer_bytes)),
        );
    }
    let _ = writeln!(md);
    for p in paths {
        let _ = writeln!(
            md,
            "![{} {}]({})  Rows: [{}]({})\n",
            p.model, p.spec, p.png, p.csv, p.csv
        );
    }
}

pub fn report(runs: &[ModelRun], curves: &[CurveRun], paths: &[PathRun], info: &RunInfo) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Bandwidth report: bytes to converge, ours against real peers\n"
    );
    let _ = writeln!(
        md,
        "Command: `{}`. Machine: {}. Distances (bounding radii, eye straight on along the \
         model's front axis, 45° field of view): {}.\n",
        info.command, info.machine, info.distances
    );
    let _ = writeln!(
        md,
        "Systems: **ours** — statistical points, split while α¹ = γσ_p¹·F/z > 2 px, the wire \
         bytes (4-byte TCP frames included) of the server's stream header, Welcome, ModelInfo, the initial Update and the \
         view's Update, packed (protocol {}) and plain; **QSplat** — the real `.qs` file \
         fetched group by group while a node's sphere projects above 4 px in diameter, with its \
         frustum and normal-cone culling, record and offset-word bytes only; **COPC** — a \
         Potree-style viewer fetching the header, hierarchy pages and the LAZ chunk of every \
         visible node whose parent's spacing projects above 2 px, 1 M point budget, exact \
         byte ranges only. Each column converges from scratch; *step* sums the bytes of \
         moving from each distance to the next.\n",
        cas_protocol::msg::PROTOCOL_VERSION
    );
    let _ = writeln!(
        md,
        "Image fidelity (meshes): every view is also drawn from the input mesh — its triangles, \
         z-buffered, vertex normals interpolated, 3×3 supersampled — with the same camera and \
         the viewer's Blinn–Phong shading; ours is the converged cut drawn by the viewer's \
         software renderer (default settings: Sobol points of 1.8 px, three times Table 3.1's \
         density per pixel for nodes past 4 px, back faces drawn, 4× MSAA), QSplat's its cut \
         as square splats of each sphere's projected diameter lit from its normal. PSNR over \
         the RGB of the whole window (black background), SSIM of the luma in 8×8 windows, holes = reference pixels left at background.\n"
    );
    let _ = writeln!(
        md,
        "Frame time (meshes): each system's frame drawn once by the same software renderer on \
         this machine's CPU cores — ours generating its points from the cut, QSplat splatting \
         its drawn spheres — with the points or splats it drew; a GPU is not timed here.\n"
    );
    let _ = writeln!(
        md,
        "Image fidelity (scans, against COPC): every input point is drawn as a disc in its \
         tangent plane with the radius of its 8th nearest neighbour (at most 3× the median), \
         3×3 supersampled, unlit; ours is drawn unlit too, and the COPC viewer's visible chunks \
         as squares of Potree's adaptive size (the level's spacing projected, at least 1 px), \
         unlit.\n"
    );
    let _ = writeln!(
        md,
        "Not in this report: GPU frame times, image fidelity along the paths. In BENCHMARKS.md: \
         Draco's rate–distortion (`scripts/draco-rd.sh`), the octree comparison of Table 6.3 \
         (`cas-server build --hierarchy octree`) and the link model (`cas-bench links`).\n"
    );
    curves_section(&mut md, curves);
    paths_section(&mut md, paths);
    for run in runs {
        let peer = run.peer;
        let _ = writeln!(md, "## {} at {} against {peer}\n", run.model, run.size);
        let _ = writeln!(
            md,
            "| d | ours packed KB | ours plain KB | ours cut | {peer} KB | ours / {peer} | \
             ours PSNR dB / SSIM / holes | {peer} PSNR dB / SSIM / holes | \
             ours ms (points) | {peer} ms (splats) |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
        let (mut ours, mut plain, mut theirs, mut ours_step, mut their_step) = (0, 0, 0, 0, 0);
        for r in &run.rows {
            let peer_bytes = r.qsplat_scratch.or(r.copc_scratch).unwrap_or(0);
            ours += r.ours_scratch_packed;
            plain += r.ours_scratch_plain;
            theirs += peer_bytes;
            ours_step += r.ours_step_packed;
            their_step += r.qsplat_step.or(r.copc_step).unwrap_or(0);
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.distance_radii,
                kb(r.ours_scratch_packed),
                kb(r.ours_scratch_plain),
                r.ours_cut,
                kb(peer_bytes),
                ratio(r.ours_scratch_packed, peer_bytes),
                fidelity(r.ours_fidelity),
                fidelity(r.qsplat_fidelity.or(r.copc_fidelity)),
                frame(r.ours_frame_ms, r.ours_points),
                frame(
                    r.qsplat_frame_ms.or(r.copc_frame_ms),
                    r.qsplat_splats.or(r.copc_points)
                ),
            );
        }
        let _ = writeln!(
            md,
            "| **sum** | **{}** | {} | | **{}** | **{}** | | | | |",
            kb(ours),
            kb(plain),
            kb(theirs),
            ratio(ours, theirs)
        );
        let _ = writeln!(
            md,
            "| step | {} | | | {} | {} | | | | |\n",
            kb(ours_step),
            kb(their_step),
            ratio(ours_step, their_step)
        );
        let _ = writeln!(md, "![{} {}]({})\n", run.model, run.size, run.png);
        let _ = writeln!(md, "Rows: [{}]({})\n", run.csv, run.csv);
    }
    md
}
