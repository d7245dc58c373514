//! Computes `UWHUNT_SOURCE_DIGEST`: FNV-1a (64 bit) over the relative path and bytes of every
//! file under `src/`, and of `Cargo.toml` and `Cargo.lock`, in sorted path order. A paper
//! unit's digest includes it, so units computed by other code (the program version alone,
//! 0.1.0 for every build so far, does not tell) are never taken for complete.

use std::path::{Path, PathBuf};

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    println!("cargo:rerun-if-changed=src");
    println!("cargo:rerun-if-changed=Cargo.toml");
    println!("cargo:rerun-if-changed=Cargo.lock");
    let mut all = Vec::new();
    files(Path::new("src"), &mut all);
    for f in ["Cargo.toml", "Cargo.lock"] {
        if Path::new(f).is_file() {
            all.push(PathBuf::from(f));
        }
    }
    // Paths with '/' on every OS, sorted as strings, so the order is the same everywhere.
    let mut named: Vec<(String, PathBuf)> = all
        .into_iter()
        .map(|p| (p.to_string_lossy().replace('\\', "/"), p))
        .collect();
    named.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for (name, path) in &named {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {name}: {e}"));
        eat(name.as_bytes());
        eat(&[0]);
        eat(&(bytes.len() as u64).to_le_bytes());
        eat(&bytes);
    }
    println!("cargo:rustc-env=UWHUNT_SOURCE_DIGEST={h:016x}");
}
