//! Running a PyTorch twin script of a benchmark (`bench/<script>` at the repository root) in
//! the same process run, shared by `bench_policy` and `bench_ops`.

use std::path::Path;

/// Runs `bench/<script>` with the interpreter `python` and `args`, prints every output line
/// that is not a result as `[torch] <line>`, and returns the results' payloads (the text after
/// `RESULT ` on each such line). `None`, with the reason on stderr, when the interpreter cannot
/// start or the script fails.
pub fn run(python: &str, script: &str, args: &[String]) -> Option<Vec<String>> {
    // Built from the root package or from olx-policy (whose manifest sits one level down).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = [
        root.join("bench").join(script),
        root.join("../bench").join(script),
    ]
    .into_iter()
    .find(|p| p.exists())
    .unwrap_or_else(|| root.join("bench").join(script));
    let out = match std::process::Command::new(python)
        .arg(path)
        .args(args)
        .output()
    {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            eprintln!("{script} failed: {}", String::from_utf8_lossy(&o.stderr));
            return None;
        }
        Err(e) => {
            eprintln!("cannot run {python}: {e}");
            return None;
        }
    };
    let mut results = Vec::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        match line.strip_prefix("RESULT ") {
            Some(rest) => results.push(rest.to_string()),
            None => println!("[torch] {line}"),
        }
    }
    Some(results)
}
