//! The map parser on arbitrary bytes: a grid or a typed error, never a panic; a parsed grid
//! writes back to MovingAI text that parses to the same grid.
#![no_main]

use libfuzzer_sys::fuzz_target;
use qpath_environments::{parse_map, to_movingai};

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(grid) = parse_map(text, "fuzz.map".as_ref()) {
            let again = parse_map(&to_movingai(&grid), "round.map".as_ref()).expect("round trip parses");
            assert_eq!(again, grid);
        }
    }
});
