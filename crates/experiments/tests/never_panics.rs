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

/// A valid one-map spec with movers, a `[dynamic]` table and a `[[maps]]` set whose values
/// are drawn at random: the deeper validation (routes, speeds, sizes, densities, buckets) must
/// also answer with an error, never a panic or an abort on a huge allocation.
fn dynamic_and_set_like() -> impl Strategy<Value = String> {
    let number = || prop_oneof!["-?[0-9]{1,20}", "-?[0-9]\\.[0-9]{1,3}", "nan|inf"];
    let pair = || "\\[-?[0-9]{1,6}, -?[0-9]{1,6}\\]";
    let route =
        || proptest::collection::vec(pair(), 0..5).prop_map(|p| format!("[{}]", p.join(", ")));
    let family = || {
        prop_oneof![
            Just("random"),
            Just("maze"),
            Just("rooms"),
            Just("warehouse"),
            Just("caves")
        ]
    };
    (
        route(),
        pair(),
        number(),
        number(),
        number(),
        any::<bool>(),
        family(),
        proptest::collection::vec(pair(), 0..3),
        number(),
        "\\[[0-9, ]{0,12}\\]",
    )
        .prop_map(
            |(route, walk, speed, budget, radius, set, family, sizes, density, buckets)| {
                let mut text = "name = \"f\"\ntitle = \"t\"\nseeds = 1\nepisodes = 2\neval_every = 1\n\
                     [environment]\nstep_cap = 10\n"
                    .to_string();
                if set {
                    text.push_str(&format!(
                        "[[maps]]\nfamily = \"{family}\"\nsizes = [{}]\ndensity = {density}\n\
                         [[maps]]\nfile = \"room.map\"\nscen = \"room.scen\"\nbuckets = {buckets}\n",
                        sizes.join(", ")
                    ));
                } else {
                    text.push_str("map = \"room.map\"\nstart = [0, 0]\ngoal = [4, 2]\n");
                    text.push_str(&format!(
                        "[[environment.movers]]\nname = \"a\"\nroute = {route}\nspeed = {speed}\n\
                         [[environment.movers]]\nname = \"b\"\nrandom_walk = {walk}\nspeed = {speed}\n\
                         [dynamic]\nbudget = {budget}\nsense_radius = {radius}\n"
                    ));
                }
                text.push_str("[[algorithms]]\nname = \"q-learning\"\n");
                text
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn movers_and_map_sets_never_panic(text in dynamic_and_set_like()) {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("room.map"), ".....\n.###.\n.....\n").unwrap();
        std::fs::write(
            dir.path().join("room.scen"),
            "version 1\n0\troom.map\t5\t3\t0\t0\t4\t2\t6\n",
        )
        .unwrap();
        let path = dir.path().join("fuzz.toml");
        std::fs::write(&path, &text).unwrap();
        if let Err(err) = load_specs(&path, false) {
            prop_assert!(err.to_string().contains("fuzz.toml"), "{}", err);
        }
    }
}
