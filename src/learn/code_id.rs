// The hash of the code that fits, computed by build.rs (which `include!`s
// this file, so it holds plain comments and needs only std and sha2) and
// recomputed by a test from the source tree to show the build's hash is of
// the sources it was built from.
//
// What it covers: every `.rs` file under `src/learn/` (the models, their
// optimisers and kernels, the standardisation, the model file and the cache)
// and `Cargo.lock` (the exact versions of nalgebra, matrixmultiply, rand and
// every other dependency). Each file enters as its path relative to the
// package root and its bytes, in sorted path order, so a renamed, added or
// removed file changes the hash as an edited one does.

/// The files the code hash covers, relative to `root` (the package root), sorted.
pub fn fitting_sources(root: &std::path::Path) -> std::io::Result<Vec<std::path::PathBuf>> {
    fn walk(root: &std::path::Path, rel: &std::path::Path, out: &mut Vec<std::path::PathBuf>) -> std::io::Result<()> {
        for e in std::fs::read_dir(root.join(rel))? {
            let e = e?;
            let p = rel.join(e.file_name());
            if e.file_type()?.is_dir() {
                walk(root, &p, out)?;
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut out = vec![std::path::PathBuf::from("Cargo.lock")];
    walk(root, std::path::Path::new("src/learn"), &mut out)?;
    out.sort();
    Ok(out)
}

/// SHA-256 (lower-case hex) of [`fitting_sources`] under `root`: for each
/// file, its relative path (with `/`) and its bytes, each preceded by its
/// length as a little-endian u64.
pub fn sources_hash(root: &std::path::Path) -> std::io::Result<String> {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    for rel in fitting_sources(root)? {
        let name = rel.to_string_lossy().replace('\\', "/");
        let bytes = std::fs::read(root.join(&rel))?;
        h.update((name.len() as u64).to_le_bytes());
        h.update(name.as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}
