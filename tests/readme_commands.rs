//! Every `cargo run --release -- …` command in the README's `sh` blocks runs
//! through the real binary, in order, in a fresh folder holding a copy of
//! `data/` (as a fresh clone would), and exits 0 — or exactly 1 where the
//! line's comment says `exits 1` (a verdict the README states as failing;
//! it applies to the line's last command). A README example that names a
//! file the repository does not ship, a flag that no longer exists, a plan
//! that no longer verifies, or a stated failure that no longer fails, fails
//! here. Everything the commands write is ignored by the repository's
//! `.gitignore` (issue 16, item 8), so following the README leaves a clean
//! `git status`.

use std::path::Path;
use std::process::Command;

/// The README's shell commands that run the binary, as argument lists with
/// the exit code expected, in order; `a && b` gives two, a trailing
/// `# comment` is dropped (but for `exits 1`, see the module docs).
fn readme_binary_commands() -> Vec<(Vec<String>, i32)> {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).expect("README.md");
    let mut in_sh = false;
    let mut commands = Vec::new();
    for line in readme.lines() {
        let trimmed = line.trim();
        if trimmed.starts_with("```") {
            in_sh = !in_sh && trimmed == "```sh";
            continue;
        }
        if !in_sh {
            continue;
        }
        let (code, comment) = trimmed.split_once(" #").unwrap_or((trimmed, ""));
        let first = commands.len();
        for part in code.trim().split("&&") {
            if let Some(args) = part.trim().strip_prefix("cargo run --release --") {
                commands.push((args.split_whitespace().map(str::to_owned).collect(), 0));
            }
        }
        if comment.contains("exits 1") && commands.len() > first {
            commands.last_mut().unwrap().1 = 1;
        }
    }
    commands
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

#[test]
fn readme_commands_run_on_a_fresh_checkout() {
    let commands = readme_binary_commands();
    // The two first commands (plan, verify) and the examples below them.
    assert!(
        commands.len() >= 6,
        "found only {} README commands: {commands:?}",
        commands.len()
    );
    assert_eq!(
        commands[0].0.first().map(String::as_str),
        Some("plan"),
        "the README's first command plans"
    );
    let dir = tempfile::tempdir().unwrap();
    copy_dir(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("data"),
        &dir.path().join("data"),
    );
    for (args, expected) in &commands {
        let out = Command::new(env!("CARGO_BIN_EXE_wholearm"))
            .args(args)
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(*expected),
            "README command `wholearm {}` exited {:?}, the README says {expected}\nstdout:\n{}\nstderr:\n{}",
            args.join(" "),
            out.status.code(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let written: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap())
        .map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            if e.file_type().unwrap().is_dir() {
                name + "/"
            } else {
                name
            }
        })
        .filter(|name| name != "data/")
        .collect();
    assert!(written.len() >= 3, "the README's commands wrote only {written:?}");
    let ignore = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(".gitignore")).expect(".gitignore");
    let patterns: Vec<&str> = ignore.lines().map(str::trim).collect();
    let unignored: Vec<&String> = written
        .iter()
        .filter(|name| {
            let bare = name.trim_end_matches('/');
            !patterns
                .iter()
                .any(|p| *p == format!("/{name}") || *p == format!("/{bare}") || *p == name.as_str())
        })
        .collect();
    assert!(
        unignored.is_empty(),
        "the README's commands write {unignored:?}, which .gitignore does not ignore"
    );
}
