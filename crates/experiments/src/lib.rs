//! Declarative experiment specs, the parallel runner, the analysis, tables, figures, Rerun
//! recordings and the report.
//!
//! Data flows one way, one stage per module: a [`spec`] file is validated into a typed [`Spec`]
//! (the MDP built, the learners configured); the [`runner`] trains every (learner, seed) job in
//! parallel and returns plain [`RunResult`]s in job order ([`shards`] writes and reads them for
//! sweeps split across machines); [`analysis`] computes once everything the outputs need;
//! [`produce`] writes the [`tables`], [`figures`] and [`recording`] from it, staged and then
//! moved into place ([`output`]); [`scaling`] and [`aggregate`] add a map set's own tables; [`report`] writes
//! `REPORT.md` from the outcomes of every spec; [`cli`] is the `run`, `merge` and `reproduce`
//! commands; [`tasks`] lists a spec's runs for other implementations (`qpath tasks`). This is the only crate that knows serde, polars, plotters and rerun.

pub mod aggregate;
pub mod analysis;
pub mod cli;
pub mod external;
pub mod figures;
pub mod output;
pub mod produce;
pub mod recording;
pub mod report;
pub mod runner;
pub mod scaling;
pub mod seeds;
pub mod shards;
pub mod spec;
pub mod stats;
pub mod tables;
pub mod tasks;

pub use analysis::{Analysis, SpecOutcome, analyze};
pub use output::OutputError;
pub use produce::{LiveViewer, ProduceOptions, produce, produce_set};
pub use runner::{RunResult, Shard, run_spec};
pub use scaling::SetOutcome;
pub use spec::{Spec, SpecError, load_specs};

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::Path;

    /// The modules of this crate and, per module, the modules its code names (`crate::m`).
    fn imports() -> BTreeMap<String, Vec<String>> {
        let src =
            Path::new(&std::env::var("CARGO_MANIFEST_DIR").expect("run through cargo")).join("src");
        let mut files = vec![src.clone()];
        let mut graph: BTreeMap<String, Vec<String>> = BTreeMap::new();
        while let Some(path) = files.pop() {
            if path.is_dir() {
                files.extend(std::fs::read_dir(&path).unwrap().map(|e| e.unwrap().path()));
                continue;
            }
            let relative = path.strip_prefix(&src).unwrap();
            let module = relative
                .components()
                .next()
                .unwrap()
                .as_os_str()
                .to_string_lossy()
                .trim_end_matches(".rs")
                .to_string();
            if module == "lib" {
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let used = graph.entry(module.clone()).or_default();
            for line in text.lines().filter(|l| !l.trim_start().starts_with("//")) {
                for part in line.split("crate::").skip(1) {
                    let name: String = part
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    if name != module && !used.contains(&name) {
                        used.push(name);
                    }
                }
            }
        }
        graph
    }

    #[test]
    fn modules_import_through_module_paths_and_form_no_cycle() {
        let graph = imports();
        for (module, used) in &graph {
            for name in used {
                assert!(
                    graph.contains_key(name),
                    "{module} names crate::{name}, which is not a module: import it from its module"
                );
            }
        }
        // Depth-first search for a back edge.
        fn visit<'a>(
            graph: &'a BTreeMap<String, Vec<String>>,
            module: &'a str,
            path: &mut Vec<&'a str>,
            done: &mut Vec<&'a str>,
        ) {
            if done.contains(&module) {
                return;
            }
            assert!(
                !path.contains(&module),
                "module cycle: {} -> {module}",
                path.join(" -> ")
            );
            path.push(module);
            for next in &graph[module] {
                visit(graph, next, path, done);
            }
            path.pop();
            done.push(module);
        }
        let mut done = Vec::new();
        for module in graph.keys() {
            visit(&graph, module, &mut Vec::new(), &mut done);
        }
        assert!(graph.len() >= 14, "{graph:?}");
    }
}
