//! Golden encodings of every wire message at this protocol version. bincode encodes by
//! position, so changing a wire type changes these bytes: when this test fails, the wire
//! changed — bump `PROTOCOL_VERSION` and replace the bytes below (the failure prints them).
//! The stream header that precedes every connection's messages is pinned too.
//! Parts that are deflated (packed Updates, codebook blobs) are pinned by decoding: the pinned
//! bytes must still decode to the same message, whatever a newer deflate would write.

use cas_protocol::NodeId;
use cas_protocol::codebook::Codebooks;
use cas_protocol::codebook::grid::grid_value;
use cas_protocol::msg::{
    Camera, ClientMsg, DeltaOp, Elided, ErrorCode, LightRequest, LightSource, ModelInfo,
    ModelSummary, PROTOCOL_VERSION, RecordLayout, ServerMsg, ShadowKind, ShadowUpdate, UpAxisHint,
    Update, View, ViewMode, decode_client, decode_server, encode_client, encode_server,
    encode_update_packed,
};
use cas_protocol::quant::{ModelCodec, ModelKind, QuantParams};
use cas_protocol::stream_header;

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).expect("hex"))
        .collect()
}

fn client_cases() -> Vec<(ClientMsg, &'static str)> {
    vec![
        (ClientMsg::hello("golden"), GOLDEN_CLIENT[0]),
        (
            ClientMsg::OpenModel {
                name: "bunny".into(),
            },
            GOLDEN_CLIENT[1],
        ),
        (
            ClientMsg::View(View {
                seq: 300,
                camera: Camera {
                    eye: [0.0, 0.5, 2.0],
                    target: [0.0; 3],
                    up: [0.0, 1.0, 0.0],
                    fov_y_rad: 0.75,
                    near: 0.01,
                    far: 10.0,
                },
                viewport_px: [1024, 768],
                mode: ViewMode::OnDemand {
                    window_px: [0, 0, 64, 32],
                },
                budget_bytes: Some(65_536),
            }),
            GOLDEN_CLIENT[2],
        ),
        (
            ClientMsg::Resume {
                model: "bunny".into(),
                cut: vec![NodeId(2), NodeId(6), NodeId(7)],
                hollow: vec![NodeId(1), NodeId(3)],
            },
            GOLDEN_CLIENT[3],
        ),
        (ClientMsg::Ping { nonce: 9 }, GOLDEN_CLIENT[4]),
        (ClientMsg::Bye, GOLDEN_CLIENT[5]),
        (
            ClientMsg::SetLight {
                seq: 3,
                light: Some(LightRequest {
                    source: LightSource::Directional {
                        toward: [0.0, 1.0, 0.5],
                        angular_radius_rad: 0.25,
                    },
                    shadows: ShadowKind::Soft,
                }),
            },
            GOLDEN_CLIENT[6],
        ),
        (
            ClientMsg::SetLight {
                seq: 4,
                light: None,
            },
            GOLDEN_CLIENT[7],
        ),
        (
            ClientMsg::hello_with_token("golden", Some("cas1.x.y".into())),
            GOLDEN_CLIENT[8],
        ),
    ]
}

fn codec(on_grid: bool) -> ModelCodec {
    let v = |k: i32, raw: f32| {
        if on_grid {
            grid_value(k).expect("grid")
        } else {
            raw
        }
    };
    ModelCodec {
        kind: ModelKind::Statistical,
        quant: QuantParams {
            offset: [100.0, 0.0, -2.5],
            bbox_min: [-1.0, -1.0, -0.5],
            bbox_max: [1.0, 1.0, 0.5],
        },
        codebooks: Codebooks {
            sigma_p: vec![[v(-100, 0.3), v(-200, 0.2), v(-300, 0.1)]],
            sigma_n: vec![[v(-50, 0.5), v(-60, 0.25)]],
            sigma_c: vec![],
        },
        has_color: false,
        dp: None,
    }
}

fn update() -> Update {
    let record = |seed: u8| -> Vec<u8> {
        (0..13u8)
            .map(|i| seed.wrapping_mul(31).wrapping_add(i))
            .collect()
    };
    let children = |seed: u8| [record(seed), record(seed + 1)].concat();
    Update {
        seq: 4,
        view_seq: 300,
        ops: vec![
            DeltaOp::merge(NodeId(12)),
            DeltaOp::Merge {
                node: NodeId(13),
                record: Some(record(9)),
            },
            DeltaOp::split(NodeId(3), children(1)),
            DeltaOp::Split {
                node: NodeId(2),
                children: record(5),
                elided: Elided {
                    left: true,
                    right: false,
                },
            },
        ],
        cut_len: 40,
        cut_digest: 0x0123_4567_89ab_cdef,
        converged: true,
    }
}

/// A first Update large enough that its packed form wins, eliding the records of the nodes
/// it splits again.
fn first_update() -> Update {
    let record = |id: u64, k: u8| -> Vec<u8> {
        (0..13u8)
            .map(|i| (id as u8).wrapping_mul(3).wrapping_add(k).wrapping_add(i))
            .collect()
    };
    let mut ops = vec![DeltaOp::Root { record: None }];
    for id in 1..64u64 {
        let (left, right) = (2 * id, 2 * id + 1);
        let elided = Elided {
            left: left < 64,
            right: right < 64,
        };
        let mut children = Vec::new();
        if !elided.left {
            children.extend(record(left, 0));
        }
        if !elided.right {
            children.extend(record(right, 1));
        }
        ops.push(DeltaOp::Split {
            node: NodeId(id),
            children,
            elided,
        });
    }
    Update {
        seq: 0,
        view_seq: 0,
        ops,
        cut_len: 64,
        cut_digest: 77,
        converged: true,
    }
}

fn server_cases() -> Vec<(ServerMsg, &'static str)> {
    vec![
        (
            ServerMsg::Welcome {
                version: PROTOCOL_VERSION,
                server_name: "cas".into(),
                models: vec![ModelSummary {
                    name: "bunny".into(),
                    kind: ModelKind::Statistical,
                    nodes: 6823,
                    input_points: 35_947,
                }],
                packed_updates: true,
            },
            GOLDEN_SERVER[0],
        ),
        (
            ServerMsg::ModelInfo(ModelInfo {
                name: "bunny".into(),
                codec: codec(true),
                nodes: 6823,
                max_depth: 15,
                input_points: 35_947,
                up: Some(UpAxisHint::Z),
            }),
            GOLDEN_SERVER[1],
        ),
        (
            ServerMsg::ModelInfo(ModelInfo {
                name: "old".into(),
                codec: codec(false),
                nodes: 1,
                max_depth: 0,
                input_points: 1,
                up: None,
            }),
            GOLDEN_SERVER[2],
        ),
        (ServerMsg::Update(update()), GOLDEN_SERVER[3]),
        (
            ServerMsg::Error {
                code: ErrorCode::BadResume,
                message: "no".into(),
            },
            GOLDEN_SERVER[4],
        ),
        (ServerMsg::Pong { nonce: 9 }, GOLDEN_SERVER[5]),
        (ServerMsg::Bye, GOLDEN_SERVER[6]),
        (
            ServerMsg::Shadows(ShadowUpdate {
                light_seq: 3,
                nodes: vec![NodeId(4), NodeId(5), NodeId(300)],
                visibility: vec![0, 200, 255],
                complete: true,
            }),
            GOLDEN_SERVER[7],
        ),
        (
            ServerMsg::Error {
                code: ErrorCode::Unauthorized,
                message: "time".into(),
            },
            GOLDEN_SERVER[8],
        ),
    ]
}

const GOLDEN_CLIENT: [&str; 9] = [
    "000706676f6c64656e0100",
    "010562756e6e79",
    "02fb2c01000000000000003f00000040000000000000000000000000000000000000803f000000000000403f0ad7233c00002041fb0004fb0003010000402001fc00000100",
    "030562756e6e7903020401020102",
    "0409",
    "05",
    "06030101000000000000803f0000003f0000803e01",
    "060400",
    "000706676f6c64656e010108636173312e782e79",
];
const GOLDEN_SERVER: [&str; 9] = [
    "00000703636173010562756e6e7900fba71afb6b8c01",
    "00010562756e6e79000000000000005940000000000000000000000000000004c0000080bf000080bf000000bf0000803f0000803f0000003f0c0163646438ce7802089345000000fba71a0ffb6b8c0101",
    "0001036f6c64000000000000005940000000000000000000000000000004c0000080bf000080bf000000bf0000803f0000803f0000003f1900636464983573a6ddd9333e407cc6968181c19e81a1c10e00000001000100",
    "000204fb2c0104020c00020d010d1718191a1b1c1d1e1f2021222301031a1f202122232425262728292a2b3e3f404142434445464748494a000001020d9b9c9d9e9fa0a1a2a3a4a5a6a7010028fdefcdab896745230101",
    "000303026e6f",
    "000409",
    "0005",
    "000603040401a7020300c8ff01",
    "00030c0474696d65",
];
const GOLDEN_PACKED_UPDATE: &str = concat!(
    "01ac0201a58f310ac23014865f5e2486369393740a8e4e251730b8bb7802e9e211c42d144fe2e2354a6fe00dbc430757",
    "07a985e4555adefff1c27b5f08bc00f8037cb314799e01ec042f9d3ff5ecabbe73c79fada8fba1f3127879e10231aefa",
    "96ba9102942902294b72d55dcadb50960441a608d2925cb461f1b4654cb14d9d2d378eb0ce0ae0c530f757ccac27a618",
    "91c0cc8af9ff476843139a7a38efd1dcfe9d15f07266eeaf63a3b259ef3f",
);

#[test]
fn protocol_version_matches_the_golden_bytes() {
    assert_eq!(PROTOCOL_VERSION, 7, "a new version needs new golden bytes");
}

#[test]
fn the_stream_header_is_pinned() {
    // "CASS", then the version as u32 little-endian: what each end sends before any message.
    assert_eq!(hex(&stream_header::header()), "4341535307000000");
    assert_eq!(stream_header::check(&unhex("4341535307000000")), Ok(7));
}

#[test]
fn client_messages_encode_to_the_golden_bytes() {
    for (msg, golden) in client_cases() {
        let bytes = encode_client(&msg).expect("encode");
        assert_eq!(hex(&bytes), golden, "{msg:?}");
        assert_eq!(decode_client(&unhex(golden)).expect("decode"), msg);
    }
}

#[test]
fn server_messages_decode_from_the_golden_bytes() {
    for (i, (msg, golden)) in server_cases().into_iter().enumerate() {
        assert_eq!(
            decode_server(&unhex(golden)).expect("decode"),
            msg,
            "case {i}: now encodes as {}",
            hex(&encode_server(&msg).expect("encode"))
        );
        // Messages without deflated parts must also encode to exactly these bytes.
        if !matches!(msg, ServerMsg::ModelInfo(_)) {
            assert_eq!(
                hex(&encode_server(&msg).expect("encode")),
                golden,
                "case {i}"
            );
        }
    }
}

#[test]
fn packed_update_decodes_from_the_golden_bytes() {
    let layout = RecordLayout::Statistical {
        position_bits: [11, 11, 10],
        color: false,
    };
    let now = encode_update_packed(first_update(), layout).expect("encode");
    assert_eq!(now[0], 1, "the sample must travel packed (wire variant 1)");
    assert_eq!(
        decode_server(&unhex(GOLDEN_PACKED_UPDATE)).expect("decode"),
        ServerMsg::Update(first_update()),
        "now encodes as {}",
        hex(&now)
    );
}
