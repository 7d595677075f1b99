//! Writing outputs so that nothing half-written is ever left in place: every file of a run goes
//! to a staging folder first and is renamed into the output folder only when all succeeded.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file could not be written or moved.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// An I/O error without a known path (inside a writer).
    #[error(transparent)]
    Write(#[from] std::io::Error),
    /// Polars failed to build or write a table.
    #[error("table: {0}")]
    Polars(#[from] polars::prelude::PolarsError),
    /// Plotters failed to draw.
    #[error("figure: {0}")]
    Plot(String),
    /// The Rerun SDK failed.
    #[error("recording: {0}")]
    Recording(String),
}

pub(crate) fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A staging folder inside the output folder (same file system, so renames are atomic).
/// Shared by the specs of a file whose outputs are written in parallel.
#[derive(Debug)]
pub struct Staging {
    out: PathBuf,
    stage: PathBuf,
    files: Mutex<Vec<PathBuf>>,
    committed: bool,
}

impl Staging {
    /// Starts staging outputs of `name` for `out`, clearing what an interrupted run left.
    pub fn new(out: &Path, name: &str) -> Result<Self, OutputError> {
        let stage = out.join(format!(".staging-{name}"));
        if stage.exists() {
            std::fs::remove_dir_all(&stage).map_err(io_at(&stage))?;
        }
        std::fs::create_dir_all(&stage).map_err(io_at(&stage))?;
        Ok(Self {
            out: out.to_path_buf(),
            stage,
            files: Mutex::new(Vec::new()),
            committed: false,
        })
    }

    /// The staging path for the output `relative` (e.g. `tables/fig1_runs.csv`).
    pub fn file(&self, relative: &str) -> Result<PathBuf, OutputError> {
        let path = self.stage.join(relative);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(io_at(parent))?;
        }
        self.files
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .push(PathBuf::from(relative));
        Ok(path)
    }

    /// Moves every staged file into place and removes the staging folder.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, OutputError> {
        let mut placed = Vec::new();
        let files = self
            .files
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        for relative in files.iter() {
            let from = self.stage.join(relative);
            let to = self.out.join(relative);
            if let Some(parent) = to.parent() {
                std::fs::create_dir_all(parent).map_err(io_at(parent))?;
            }
            std::fs::rename(&from, &to).map_err(io_at(&to))?;
            placed.push(to);
        }
        self.committed = true;
        std::fs::remove_dir_all(&self.stage).map_err(io_at(&self.stage))?;
        Ok(placed)
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            // Best effort: a failed run leaves the previous outputs and no staging debris.
            let _ = std::fs::remove_dir_all(&self.stage);
        }
    }
}

/// Writes `contents` to `path` atomically (temp file in the same folder, then rename).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), OutputError> {
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(io_at(parent))?;
    let temp = parent.join(format!(
        ".{}.tmp",
        path.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default()
    ));
    std::fs::write(&temp, contents).map_err(io_at(&temp))?;
    std::fs::rename(&temp, path).map_err(io_at(path))
}
