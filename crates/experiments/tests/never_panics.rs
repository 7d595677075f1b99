//! Property-based fuzzing of the spec loader: arbitrary TOML-ish text gives a spec or a
//! `SpecError` naming the file, never a panic.

use proptest::prelude::*;
use qpath_experiments::load_specs;

fn spec_like() -> impl Strategy<Value = String> {
    let value = || {
        prop_oneof![
            "-?[0-9]{1,22}",
            "-?[0-9]\\.[0-9]{1,3}",
            "nan|inf|-inf",
            "\"[a-z.-]{0,12}\"",
            "\\[[0-9, -]{0,9}\\]"
        ]
    };
    let key = || {
        prop_oneof![
            Just("name"),
            Just("title"),
            Just("seed"),
            Just("seeds"),
            Just("episodes"),
            Just("eval_every"),
            Just("convergence_tolerance"),
            Just("colour")
        ]
    };
    let env_key = || {
        prop_oneof![
            Just("map"),
            Just("start"),
            Just("goal"),
            Just("connectivity"),
            Just("collision"),
            Just("step_cap")
        ]
    };
    let alg_key = || prop_oneof![Just("name"), Just("label"), Just("params")];
    (
        proptest::collection::vec((key(), value()), 0..8),
        proptest::collection::vec((env_key(), value()), 0..7),
        proptest::collection::vec((alg_key(), value()), 0..4),
    )
        .prop_map(|(top, env, alg)| {
            let mut text = String::new();
            for (k, v) in top {
                text.push_str(&format!("{k} = {v}\n"));
            }
            text.push_str("[environment]\n");
            for (k, v) in env {
                text.push_str(&format!("{k} = {v}\n"));
            }
            text.push_str("[[algorithms]]\n");
            for (k, v) in alg {
                text.push_str(&format!("{k} = {v}\n"));
            }
            text
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn spec_loader_never_panics(text in prop_oneof![spec_like(), any::<String>()]) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fuzz.toml");
        std::fs::write(&path, &text).unwrap();
        if let Err(err) = load_specs(&path, false) {
            prop_assert!(err.to_string().contains("fuzz.toml"), "{}", err);
        }
    }
}
