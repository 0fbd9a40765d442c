//! Every assembled WGSL module parses and validates with naga (the front end wgpu uses), and
//! every .wgsl file of the crate is part of some module.

use std::path::Path;

use naga::valid::{Capabilities, ValidationFlags, Validator};

#[test]
fn every_module_validates() {
    for (name, source) in cas_shaders::MODULES {
        let module = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        let mut validator = Validator::new(ValidationFlags::all(), Capabilities::all());
        if let Err(e) = validator.validate(&module) {
            panic!("{name}: {}", e.emit_to_string(source));
        }
    }
}

#[test]
fn every_wgsl_file_is_listed_and_used() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("wgsl");
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .expect("wgsl dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    on_disk.sort();
    assert_eq!(on_disk, cas_shaders::FILES);
    for file in cas_shaders::FILES {
        let text = std::fs::read_to_string(dir.join(file)).expect("read");
        assert!(
            cas_shaders::MODULES
                .iter()
                .any(|(_, m)| m.contains(text.as_str())),
            "{file} is in no module"
        );
    }
}

/// The host mirrors have the sizes naga lays the WGSL structs out with.
#[test]
fn host_mirrors_match_wgsl_layouts() {
    use cas_shaders::types::*;
    use std::mem::size_of;
    let expected: &[(&str, usize)] = &[
        ("Frame", size_of::<FrameUniforms>()),
        ("GpuNode", size_of::<GpuNode>()),
        ("GpuPoint", size_of::<GpuPoint>()),
        ("NodeDraw", size_of::<NodeDraw>()),
        ("DrawState", size_of::<DrawState>()),
        ("Tables", size_of::<Tables>()),
        ("DpFrame", size_of::<DpFrameUniforms>()),
        ("DpDraw", size_of::<DpDraw>()),
    ];
    let mut found = std::collections::HashSet::new();
    for (_, source) in cas_shaders::MODULES {
        let module = naga::front::wgsl::parse_str(source).expect("parse");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        for (handle, ty) in module.types.iter() {
            let Some(name) = ty.name.as_deref() else {
                continue;
            };
            if let Some((_, size)) = expected.iter().find(|(n, _)| *n == name) {
                assert_eq!(layouter[handle].size as usize, *size, "{name}");
                found.insert(name.to_owned());
            }
        }
    }
    assert_eq!(found.len(), expected.len(), "structs seen: {found:?}");
}

/// Every module that declares the f32 constant `name` gives it the host's `value`; returns
/// how many do.
fn f32_constant_modules(name: &str, value: f32) -> usize {
    let mut seen = 0;
    for (module_name, source) in cas_shaders::MODULES {
        let module = naga::front::wgsl::parse_str(source).expect("parse");
        for (_, c) in module.constants.iter() {
            if c.name.as_deref() != Some(name) {
                continue;
            }
            match module.global_expressions[c.init] {
                naga::Expression::Literal(naga::Literal::F32(v)) => {
                    assert_eq!(v, value, "{module_name}: {name}");
                    seen += 1;
                }
                ref e => panic!("{module_name}: {name} is {e:?}"),
            }
        }
    }
    seen
}

/// The point-size scale's range is the same number in WGSL and on the host, so the fourth
/// colour byte of a point means the same size on every path.
#[test]
fn point_scale_max_matches_the_host() {
    let seen = f32_constant_modules("POINT_SCALE_MAX", cas_shaders::types::POINT_SCALE_MAX);
    // generate, points and pull include sprite.wgsl.
    assert!(seen >= 3, "POINT_SCALE_MAX seen in {seen} modules");
}

/// Magnified nodes grow to the same count on the GPU as on the host.
#[test]
fn magnified_point_cap_matches_the_host() {
    let seen = f32_constant_modules(
        "MAX_MAGNIFIED_POINTS",
        cas_shaders::types::MAX_MAGNIFIED_POINTS,
    );
    // generate and pull include cull.wgsl.
    assert!(seen >= 2, "MAX_MAGNIFIED_POINTS seen in {seen} modules");
    let seen = f32_constant_modules("MAGNIFIED_DENSITY", cas_shaders::types::MAGNIFIED_DENSITY);
    assert!(seen >= 2, "MAGNIFIED_DENSITY seen in {seen} modules");
}

/// The vertex-pulling draw issues as many vertices per node as pull.wgsl expects.
#[test]
fn pull_point_count_matches_the_host() {
    let source = cas_shaders::MODULES
        .iter()
        .find(|(name, _)| name.contains("pull"))
        .map(|(_, s)| *s)
        .expect("pull module");
    let module = naga::front::wgsl::parse_str(source).expect("parse");
    let value = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some("MAX_POINTS"))
        .map(|(_, c)| &module.global_expressions[c.init]);
    match value {
        Some(naga::Expression::Literal(naga::Literal::U32(v))) => {
            assert_eq!(*v, cas_shaders::types::PULL_MAX_POINTS);
        }
        other => panic!("pull.wgsl MAX_POINTS is {other:?}"),
    }
}

#[test]
fn point_scale_byte_round_trips() {
    use cas_shaders::types::{POINT_SCALE_MAX, pack_point_scale, unpack_point_scale};
    assert_eq!(pack_point_scale(1.0), 0);
    assert_eq!(unpack_point_scale(0x00ff_ffff), 1.0);
    assert_eq!(pack_point_scale(POINT_SCALE_MAX), 255);
    assert_eq!(unpack_point_scale(255 << 24), POINT_SCALE_MAX);
    assert_eq!(pack_point_scale(0.5), 0);
    assert_eq!(pack_point_scale(100.0), 255);
    for i in 0..=700 {
        let s = 1.0 + i as f32 * 0.01;
        let back = unpack_point_scale(pack_point_scale(s) << 24);
        assert!(
            (back - s).abs() <= 0.5 * (POINT_SCALE_MAX - 1.0) / 255.0 + 1e-6,
            "{s}"
        );
    }
}
