//! Raster frames against mpe2 1.1.1's pygame renderer: tests/golden/frames/*.png were
//! recorded by tools/golden/record_frames.py (pygame-ce 2.5.8, 700 × 700, dynamic rescaling
//! on, and off in one case) after a seeded reset and a fixed action sequence, which this test replays.
//!
//! Tolerance: every pixel equal, except in the bottom 8 % of the frame where mpe2 writes its
//! "agent sends word" captions (not drawn here): there, only the frames with no speaking
//! agent must be equal.

use std::path::Path;

use makrl_mpe::{Env, EnvConfig, MpeAction, Scenario};
use serde_json::Value;

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())));
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("png frame");
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn scenario_of(module: &str) -> Scenario {
    let text = match module {
        "simple_spread_v3" => r#"name = "simple_spread""#,
        "simple_tag_v3" => r#"name = "simple_tag""#,
        "simple_world_comm_v3" => r#"name = "simple_world_comm""#,
        "collect_treasure_v1" => r#"name = "collect_treasure""#,
        other => panic!("no frame case for {other}"),
    };
    toml::from_str(text).expect("scenario")
}

#[test]
fn frames_match_mpe2_pygame_renderer() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden/frames");
    let index: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("frames.json")).expect("index")).expect("json");
    let cases = index.as_object().expect("cases");
    assert!(cases.len() >= 5);
    for (name, case) in cases {
        let module = case["env"].as_str().expect("env");
        let mut env = Env::new(EnvConfig::mpe2(scenario_of(module))).expect("env");
        env.reset(Some(case["seed"].as_u64().expect("seed")));
        for t in 0..case["steps"].as_u64().expect("steps") as usize {
            let actions: Vec<MpeAction> =
                (0..env.num_agents()).map(|i| MpeAction::Discrete((t + i) % env.action_count(i))).collect();
            env.step(&actions).expect("step");
        }
        let (w, h, want) = decode_png(&dir.join(format!("{name}.png")));
        let dynamic = case["env_kwargs"].get("dynamic_rescaling").and_then(Value::as_bool).unwrap_or(true);
        let got = env.render_rgb(w, h, dynamic);
        assert_eq!(got.len(), want.len());
        let speaks = env.action_spaces().iter().any(|s| s.words > 0);
        let caption_rows = (f64::from(h) * 0.92) as usize;
        let (mut differ, mut differ_in_captions) = (0, 0);
        for (k, (g, e)) in got.chunks(3).zip(want.chunks(3)).enumerate() {
            if g != e {
                if k / w as usize >= caption_rows {
                    differ_in_captions += 1;
                } else {
                    differ += 1;
                }
            }
        }
        eprintln!("{name}: {differ} pixels differ above the caption band, {differ_in_captions} in it");
        assert_eq!(differ, 0, "{name}: frame differs from mpe2's");
        if !speaks {
            assert_eq!(differ_in_captions, 0, "{name}: no captions, so the band must match too");
        }
    }
}
