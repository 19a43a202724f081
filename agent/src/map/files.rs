//! The only place the agent crate reads files: a user's patrol map on disk (used by binaries).
//!
//! A map on disk is a `.graph` file plus, optionally, the `.yaml` of the same stem next to it
//! and the image that yaml names (relative to the yaml's folder, as map_server resolves it),
//! falling back to `<stem>.pgm` next to the graph (that also repairs upstream `ctcv`'s wrong
//! image name). A directory `foo/` stands for `foo/foo.graph` (the patrolling_sim layout).

use std::path::{Path, PathBuf};

use super::bundle::{MapBundle, meta_from_header};
use super::embedded;
use super::error::MapError;
use super::graph_file::{GraphFormat, parse_graph, stem_of};
use super::map_meta::parse_map_meta;
use super::pgm::parse_pgm;

/// Loads a map from a `.graph` path or a directory holding `<dirname>.graph`, detecting the
/// header format.
pub fn load_path(path: impl AsRef<Path>) -> Result<MapBundle, MapError> {
    load_path_with(path, GraphFormat::Detect)
}

/// [`load_path`] with an explicit graph format (for files `Detect` cannot decide).
pub fn load_path_with(path: impl AsRef<Path>, format: GraphFormat) -> Result<MapBundle, MapError> {
    let graph_path = graph_file_of(path.as_ref())?;
    let graph_label = graph_path.display().to_string();
    let text = read(&graph_path)?;
    let parsed = parse_graph(&String::from_utf8_lossy(&text), &graph_label, format)?;
    let name = stem_of(&graph_label).to_owned();
    let mut warnings = Vec::new();

    let yaml_path = graph_path.with_extension("yaml");
    let fallback_image = graph_path.with_extension("pgm");
    let (meta, image_path) = if yaml_path.is_file() {
        let label = yaml_path.display().to_string();
        let meta = parse_map_meta(&String::from_utf8_lossy(&read(&yaml_path)?), &label)?;
        let named = yaml_path
            .parent()
            .unwrap_or_else(|| Path::new(""))
            .join(&meta.image);
        let image_path = if named.is_file() {
            Some(named)
        } else if fallback_image.is_file() {
            warnings.push(format!(
                "{label}: names image {:?}, which does not exist; using {}",
                meta.image,
                fallback_image.display()
            ));
            Some(fallback_image)
        } else {
            return Err(MapError::MissingImage {
                yaml: label,
                image: named.display().to_string(),
                problem: if named.exists() {
                    "is not a regular file"
                } else {
                    "does not exist (nor does a .pgm of the graph's name beside it)"
                },
            });
        };
        (meta, image_path)
    } else {
        warnings.push(format!(
            "{}: not found; using the graph header's resolution and offset and default thresholds",
            yaml_path.display()
        ));
        let image = fallback_image.is_file().then_some(fallback_image);
        (meta_from_header(&parsed.graph), image)
    };
    let image = match image_path {
        Some(p) => Some(parse_pgm(&read(&p)?, &p.display().to_string())?),
        None => None,
    };
    Ok(MapBundle::assemble(name, parsed, meta, image, warnings))
}

/// An embedded map name, a generated map (`grid:WxH`, [`super::generated`]) or a path. A bare word (no `/` or `\`, not ending in `.graph`) that is
/// an embedded name loads the embedded map even if a folder of that name exists (write
/// `./cumberland` for the folder); anything else is read from disk if it exists. Unknown names
/// produce [`MapError::UnknownMap`], which lists the embedded names.
pub fn resolve(name_or_path: &str) -> Result<MapBundle, MapError> {
    if let Some(generated) = super::generated::resolve(name_or_path) {
        return generated;
    }
    let looks_like_path = name_or_path.contains(['/', '\\'])
        || name_or_path.ends_with(".graph")
        || name_or_path == "."
        || name_or_path == "..";
    if !looks_like_path
        && embedded::names()
            .iter()
            .any(|n| n.eq_ignore_ascii_case(name_or_path))
    {
        return embedded::load(name_or_path);
    }
    if looks_like_path || Path::new(name_or_path).exists() {
        return load_path(name_or_path);
    }
    Err(embedded::unknown(name_or_path))
}

/// The `.graph` file a user path stands for.
fn graph_file_of(path: &Path) -> Result<PathBuf, MapError> {
    let not_a_map = |reason: String| MapError::NotAMap {
        path: path.display().to_string(),
        reason,
    };
    if path.is_dir() {
        let dir_name = match path.file_name() {
            Some(n) => n.to_owned(),
            None => std::fs::canonicalize(path)
                .ok()
                .and_then(|p| p.file_name().map(ToOwned::to_owned))
                .ok_or_else(|| not_a_map("cannot name the directory".to_owned()))?,
        };
        let mut file = dir_name;
        file.push(".graph");
        let g = path.join(&file);
        if !g.is_file() {
            return Err(not_a_map(format!(
                "the directory has no {}",
                file.to_string_lossy()
            )));
        }
        return Ok(g);
    }
    if path.extension().is_some_and(|e| e == "graph") {
        return Ok(path.to_path_buf());
    }
    if !path.exists() {
        return Err(not_a_map("no such file or directory".to_owned()));
    }
    Err(not_a_map(
        "expected a .graph file or a directory <name>/ holding <name>.graph".to_owned(),
    ))
}

fn read(path: &Path) -> Result<Vec<u8>, MapError> {
    std::fs::read(path).map_err(|source| MapError::Io {
        path: path.display().to_string(),
        source,
    })
}
