//! Embeds every preset file `presets/<algo>/<EnvId>.toml` in the library: writes
//! `$OUT_DIR/presets_table.rs`, a sorted table of `(algo, env id, include_str!(file))`, so
//! that dropping a new file into `presets/` is all it takes to ship a preset.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    // A directory makes Cargo rescan it for any change (new, removed or edited files).
    println!("cargo:rerun-if-changed={}", root.display());
    let mut rows: Vec<(String, String, PathBuf)> = Vec::new();
    if let Ok(algos) = std::fs::read_dir(&root) {
        for algo in algos.flatten() {
            let algo_path = algo.path();
            if !algo_path.is_dir() {
                continue;
            }
            let algo_name = algo.file_name().to_string_lossy().into_owned();
            println!("cargo:rerun-if-changed={}", algo_path.display());
            let Ok(files) = std::fs::read_dir(&algo_path) else {
                continue;
            };
            for f in files.flatten() {
                let p = f.path();
                if p.extension().is_some_and(|e| e == "toml") {
                    let env = p
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    println!("cargo:rerun-if-changed={}", p.display());
                    rows.push((algo_name.clone(), env, p));
                }
            }
        }
    }
    rows.sort();
    let mut out = String::from(
        "/// `(algo, env id, TOML text)` of every file under `presets/`, sorted.\n\
         pub(crate) static EMBEDDED: &[(&str, &str, &str)] = &[\n",
    );
    for (algo, env, path) in &rows {
        let _ = writeln!(
            out,
            "    ({algo:?}, {env:?}, include_str!({:?})),",
            path.display().to_string()
        );
    }
    out.push_str("];\n");
    let dest = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"))
        .join("presets_table.rs");
    // Rewrite only on change, so dependants are not rebuilt needlessly.
    if std::fs::read_to_string(&dest).ok().as_deref() != Some(out.as_str()) {
        std::fs::write(&dest, out).expect("OUT_DIR is writable");
    }
}
