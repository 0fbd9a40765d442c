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
    Camera, ClientMsg, DeltaOp, ErrorCode, LightRequest, LightSource, ModelInfo, ModelSummary,
    PROTOCOL_VERSION, RecordLayout, ServerMsg, ShadowKind, ShadowUpdate, UpAxisHint, Update, View,
    ViewMode, decode_client, decode_server, encode_client, encode_server, encode_update_packed,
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
            DeltaOp::Merge { node: NodeId(12) },
            DeltaOp::Split {
                node: NodeId(3),
                children: children(1),
            },
            DeltaOp::Split {
                node: NodeId(2),
                children: children(5),
            },
        ],
        cut_len: 40,
        cut_digest: 0x0123_4567_89ab_cdef,
        converged: true,
    }
}

/// A first Update large enough that its packed form wins.
fn first_update() -> Update {
    let record = |id: u64, k: u8| -> Vec<u8> {
        (0..13u8)
            .map(|i| (id as u8).wrapping_mul(3).wrapping_add(k).wrapping_add(i))
            .collect()
    };
    let mut ops = vec![DeltaOp::Root {
        record: record(1, 0),
    }];
    for id in 1..32u64 {
        ops.push(DeltaOp::Split {
            node: NodeId(id),
            children: [record(2 * id, 0), record(2 * id + 1, 1)].concat(),
        });
    }
    Update {
        seq: 0,
        view_seq: 0,
        ops,
        cut_len: 32,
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
    "000606676f6c64656e0100",
    "010562756e6e79",
    "02fb2c01000000000000003f00000040000000000000000000000000000000000000803f000000000000403f0ad7233c00002041fb0004fb0003010000402001fc00000100",
    "030562756e6e7903020401",
    "0409",
    "05",
    "06030101000000000000803f0000003f0000803e01",
    "060400",
    "000606676f6c64656e010108636173312e782e79",
];
const GOLDEN_SERVER: [&str; 9] = [
    "00000603636173010562756e6e7900fba71afb6b8c01",
    "00010562756e6e79000000000000005940000000000000000000000000000004c0000080bf000080bf000000bf0000803f0000803f0000003f0c0163646438ce7802089345000000fba71a0ffb6b8c0101",
    "0001036f6c64000000000000005940000000000000000000000000000004c0000080bf000080bf000000bf0000803f0000803f0000003f1900636464983573a6ddd9333e407cc6968181c19e81a1c10e00000001000100",
    "000204fb2c0103020c01031a1f202122232425262728292a2b3e3f404142434445464748494a01021a9b9c9d9e9fa0a1a2a3a4a5a6a7babbbcbdbebfc0c1c2c3c4c5c628fdefcdab896745230101",
    "000303026e6f",
    "000409",
    "0005",
    "000603040401a7020300c8ff01",
    "00030c0474696d65",
];
const GOLDEN_PACKED_UPDATE: &str = concat!(
    "01fb77020101a5924d48545114c7dfbbefbdfbfece4c2926317de16d1a6ca0164316ba109c86c926b516d562760d2a11",
    "28244168e4e2f21c6a8220a988a816c31065e8a6349a76830e22b92813fba020f3038b166122e5aef39e82049305737e",
    "70eee1bcf3eef9df7b8fa288a3ca8a69aadbed529472757dd374839b2872b93d1b36160753714586b2d929e6b3c2392b",
    "9c4e4ceb2c12ce35e9e9c4504eaff3275b78229a1b995ef67744aa12cfee77cc2ef181ba03a7171f9c1fa9a4a6aa0353",
    "6d34426736868dc6097305dd86138663ba8dc5d9b2bec41750faf3d6d29dc5e685530be9125f6945d964d9e4e6f1f9c1",
    "b9ccdca199839f6b3f0d89b0afceffb4e271c5b1b76f26df4dec9ad839be4335685783aba6429b9a9ac118a9618c3a52",
    "63d564dcd04d4d57491d69b2fb6aa64265a48169aab2fc6df17d49c05b3dd3f8e15120163c33d6357c21948cde1ee8ef",
    "3b12cbc447ef7ebcb1a5fd4be7af6ecfc5af496f4fa0b5a6f9792ada1b3bd1d67025d3a96a9ae6dcb8f28f55d5987d3f",
    "7fae1c1e94c08bedf0238020f6a3062144d1889388218e16b4a11d9de8420249f4e026ee21855ef46310197845508444",
    "5cb48b1e911259f1caf74330e113fbc471d1242c715d3ca1ec14654b291ba6ec39caa629fb5acc0a258fa9796179c8a7",
    "bc1655a8c41eec4639b661138a6142830e506519550aaadc4b95d5e00599f7bf6ceb5f924a4156d8b99b64562a962587",
    "64983c93119993ba75897c843c97513922b99594a3324a1eb25ebe902eeb2af97af26b2f64bf80e6a03b180477301d40",
    "1439b81cdc84adfc3be631e3287f89310cafce5a1f1eaeceda355c46b7336b67d18ae6d5596bc061d87faf9dab186e8a",
    "148a3c149914e9eb7eff0d",
);

#[test]
fn protocol_version_matches_the_golden_bytes() {
    assert_eq!(PROTOCOL_VERSION, 6, "a new version needs new golden bytes");
}

#[test]
fn the_stream_header_is_pinned() {
    // "CASS", then the version as u32 little-endian: what each end sends before any message.
    assert_eq!(hex(&stream_header::header()), "4341535306000000");
    assert_eq!(stream_header::check(&unhex("4341535306000000")), Ok(6));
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
