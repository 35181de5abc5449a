//! The one rule for output folders (README "Output folders"): a command writes only into a
//! folder that does not exist yet, an empty folder, or a folder demospeedup made for the same kind
//! of output — and never into, or inside, a folder or file it reads.
//!
//! A folder this tool made carries a small marker, `.demospeedup` (`{"kind": …}`), so a user's own
//! folder that happens to hold a `config.toml` is never mistaken for a run.

use std::path::{Component, Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// The marker file's name.
pub const MARKER: &str = ".demospeedup";

/// What a folder holds; a folder of one kind is not reused for another.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// `entropy`, `segment`, `plan`, `label`, `demo`: entropy.json → labels.json → plan.json.
    Run,
    /// `train`: policy.json, normalization.json, checkpoints/.
    Policy,
    /// `eval`: metrics.json, videos/.
    Eval,
    /// `run`: demos/, proxy/, label/, fast/, eval_*/ and the report.
    Pipeline,
    /// `compare`: cells/, table, results/.
    Compare,
    /// `study labels`: cells/, study tables, results/.
    Study,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Run => "run",
            Kind::Policy => "policy",
            Kind::Eval => "evaluation",
            Kind::Pipeline => "`run` pipeline",
            Kind::Compare => "comparison",
            Kind::Study => "study",
        }
    }
}

#[derive(Serialize, Deserialize)]
struct Marker {
    kind: Kind,
}

/// Makes `out` ready for a command that writes a `kind` folder and reads `sources`: creates it
/// (with its parents) when absent, marks it, and refuses — before anything is written — a path
/// that is a file, a non-empty folder demospeedup did not make, a folder of another kind, an
/// unwritable folder, or a path equal to or inside one of the sources.
pub fn prepare(out: &Path, kind: Kind, sources: &[&Path]) -> Result<()> {
    refuse_sources(out, sources)?;
    match std::fs::read_dir(out) {
        Err(_) if !out.exists() => {
            std::fs::create_dir_all(out)
                .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
        }
        Err(_) if !out.is_dir() => {
            bail!(
                "{}: the output path is a file; --out names a folder",
                out.display()
            )
        }
        Err(e) => bail!("{}: cannot read the output folder: {e}", out.display()),
        Ok(entries) => {
            let names: Vec<String> = entries
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            if !names.is_empty() {
                match marked(out)? {
                    Some(k) if k == kind => {}
                    Some(k) => bail!(
                        "{}: a demospeedup {} folder, not a {} folder; choose another --out",
                        out.display(),
                        k.name(),
                        kind.name()
                    ),
                    None if made_before_markers(out) => {}
                    None => {
                        let mut shown: Vec<&str> = names.iter().map(String::as_str).collect();
                        shown.sort_unstable();
                        let more = shown.len().saturating_sub(3);
                        shown.truncate(3);
                        bail!(
                            "{}: exists, is not empty ({}{}) and was not made by demospeedup; \
                             choose a new or empty --out (demospeedup never writes into a folder it did not make)",
                            out.display(),
                            shown.join(", "),
                            if more > 0 { format!(" and {more} more") } else { String::new() }
                        )
                    }
                }
            }
        }
    }
    let text = serde_json::to_string(&Marker { kind })?;
    demospeedup_data::write_atomic(&out.join(MARKER), text.as_bytes())
        .with_context(|| format!("{}: cannot write into the output folder", out.display()))?;
    Ok(())
}

/// The kind a folder's marker names; `None` without a marker.
fn marked(dir: &Path) -> Result<Option<Kind>> {
    let path = dir.join(MARKER);
    if !path.is_file() {
        return Ok(None);
    }
    let m: Marker = crate::run::read_json(&path)?;
    Ok(Some(m.kind))
}

/// Folders written before the marker existed: `config/<stage>.toml` files and the merged
/// `config.toml` that [`crate::run::write_config`] writes, with its first line; or (`compare`,
/// `study`) a `cells/` folder of `<kind>-<hash>` cells.
fn made_before_markers(dir: &Path) -> bool {
    let cell = |name: &str| {
        name.rsplit_once('-').is_some_and(|(kind, hash)| {
            !kind.is_empty() && hash.len() == 16 && hash.bytes().all(|b| b.is_ascii_hexdigit())
        })
    };
    let cells = std::fs::read_dir(dir.join("cells")).is_ok_and(|it| {
        let names: Vec<String> = it
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        !names.is_empty() && names.iter().all(|n| cell(n))
    });
    let stages = std::fs::read_dir(dir.join("config")).is_ok_and(|mut it| {
        it.any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "toml")))
    });
    cells
        || stages
            && std::fs::read_to_string(dir.join("config.toml"))
                .is_ok_and(|t| t.starts_with(crate::run::CONFIG_HEADER))
}

/// Refuses an output path equal to, or inside, a path the command reads.
pub fn refuse_sources(out: &Path, sources: &[&Path]) -> Result<()> {
    let o = resolve(out);
    for src in sources {
        let Ok(s) = src.canonicalize() else { continue };
        if o == s {
            bail!(
                "--out {} is {}, which this command reads; sources are only ever read: choose another --out",
                out.display(),
                src.display()
            );
        }
        if o.starts_with(&s) {
            bail!(
                "--out {} is inside {}, which this command reads; sources are only ever read: choose an --out outside it",
                out.display(),
                src.display()
            );
        }
    }
    Ok(())
}

/// `path` made absolute with its longest existing prefix canonicalised (symlinks resolved), so a
/// folder not yet created still compares with its sources.
fn resolve(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut rest = Vec::new();
    let mut head = abs.as_path();
    loop {
        if let Ok(c) = head.canonicalize() {
            let mut p = c;
            for part in rest.iter().rev() {
                match part {
                    Component::ParentDir => {
                        p.pop();
                    }
                    Component::CurDir => {}
                    c => p.push(c.as_os_str()),
                }
            }
            return p;
        }
        match (head.parent(), head.components().next_back()) {
            (Some(parent), Some(last)) => {
                rest.push(last);
                head = parent;
            }
            _ => return abs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_creates_reuses_and_refuses() {
        let tmp = tempfile::tempdir().unwrap();
        let new = tmp.path().join("a/b");
        prepare(&new, Kind::Run, &[]).unwrap();
        assert!(new.join(MARKER).is_file());
        // Ours, same kind: reused; another kind: refused.
        std::fs::write(new.join("entropy.json"), "{}").unwrap();
        prepare(&new, Kind::Run, &[]).unwrap();
        let e = prepare(&new, Kind::Policy, &[]).unwrap_err().to_string();
        assert!(
            e.contains("a demospeedup run folder, not a policy folder"),
            "{e}"
        );
        // Empty: used.
        let empty = tmp.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        prepare(&empty, Kind::Eval, &[]).unwrap();
        // A user's folder: refused, untouched.
        let user = tmp.path().join("u");
        std::fs::create_dir(&user).unwrap();
        std::fs::write(user.join("config.toml"), "name=\"mine\"").unwrap();
        let e = prepare(&user, Kind::Run, &[]).unwrap_err().to_string();
        assert!(
            e.contains("was not made by demospeedup") && e.contains("config.toml"),
            "{e}"
        );
        assert_eq!(std::fs::read_dir(&user).unwrap().count(), 1);
        // A file.
        let file = tmp.path().join("f");
        std::fs::write(&file, "x").unwrap();
        let e = prepare(&file, Kind::Run, &[]).unwrap_err().to_string();
        assert!(e.contains("is a file"), "{e}");
        // A folder written before markers existed.
        let old = tmp.path().join("old");
        std::fs::create_dir_all(old.join("config")).unwrap();
        std::fs::write(old.join("config/train.toml"), "").unwrap();
        std::fs::write(
            old.join("config.toml"),
            format!("{}\n[train]\n", crate::run::CONFIG_HEADER),
        )
        .unwrap();
        prepare(&old, Kind::Policy, &[]).unwrap();
    }

    #[test]
    fn sources_are_never_outputs() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().join("d");
        std::fs::create_dir(&d).unwrap();
        let e = refuse_sources(&d, &[&d]).unwrap_err().to_string();
        assert!(e.contains("which this command reads"), "{e}");
        let e = refuse_sources(&d.join("sub/x"), &[&d])
            .unwrap_err()
            .to_string();
        assert!(e.contains("is inside"), "{e}");
        // Through `..` and a relative spelling.
        let e = refuse_sources(&d.join("../d/sub"), &[&d])
            .unwrap_err()
            .to_string();
        assert!(e.contains("is inside"), "{e}");
        // A sibling, or a folder that holds the source, is fine.
        refuse_sources(&tmp.path().join("d2"), &[&d]).unwrap();
        refuse_sources(tmp.path(), &[&d]).unwrap();
    }
}
