//! Property-based fuzzing of the parsers (cargo-fuzz needs a nightly toolchain, which these
//! machines cannot fetch): arbitrary input gives `Ok` or a typed error, never a panic.

use proptest::prelude::*;
use qpath_environments::{parse_map, parse_scenarios};

/// Text that looks like a map often enough to reach the deeper checks.
fn map_like() -> impl Strategy<Value = String> {
    let header = prop_oneof![
        Just("type octile\n".to_string()),
        "type [a-z]{0,8}\n",
        Just(String::new())
    ];
    let size = || {
        prop_oneof![
            (0u64..6).prop_map(|n| n.to_string()),
            "[0-9]{1,25}",
            "-?[0-9a-z.]{0,4}"
        ]
    };
    (
        header,
        size(),
        size(),
        "[.@#TGSOWx \r\t]{0,40}\n{0,3}",
        any::<bool>(),
    )
        .prop_map(|(h, height, width, rows, with_map)| {
            format!(
                "{h}height {height}\nwidth {width}\n{}{rows}",
                if with_map { "map\n" } else { "" }
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn map_parser_never_panics(text in prop_oneof![map_like(), any::<String>(), "[.#@\n]{0,60}"]) {
        let _ = parse_map(&text, "fuzz.map".as_ref());
    }

    #[test]
    fn scenario_parser_never_panics(text in prop_oneof![
        any::<String>(),
        "(version 1\n)?([0-9a-z.-]{0,6}[ \t]){0,10}\n{0,2}",
    ]) {
        let _ = parse_scenarios(&text, "fuzz.scen".as_ref());
    }

    #[test]
    fn parsed_maps_round_trip(text in "[.#@]{1,8}(\n[.#@]{1,8}){0,6}") {
        if let Ok(grid) = parse_map(&text, "fuzz.map".as_ref()) {
            let again = parse_map(&qpath_environments::to_movingai(&grid), "round.map".as_ref()).unwrap();
            prop_assert_eq!(again, grid);
        }
    }
}
