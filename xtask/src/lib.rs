//! Tests that cannot run on this machine for want of a prerequisite (qemu-system-arm, the
//! Cortex-M4F target, a Python package, root for network namespaces or a tmpfs) say so with
//! [`skip`]: one line naming what is missing and the command that installs it. The line is
//! recorded in `target/ttfs-skips/` (one file per skipped test), where `cargo xtask test`
//! reads it after the last test binary and lists the groups that did not run, so that a green
//! run without QEMU does not read as a PIL pass.
//!
//! With `TTFS_REQUIRE_ALL=1` (CI) every skip is a failure instead: the test panics with the
//! same line.
use std::path::{Path, PathBuf};

/// The variable that turns every [`skip`] into a failure.
pub const REQUIRE_ALL: &str = "TTFS_REQUIRE_ALL";

/// The folder under the target folder that holds the skips of the last run.
pub const SKIPS_DIR: &str = "ttfs-skips";

/// The target folder a binary of this build lies in (`target/<profile>/xtask`,
/// `target/<profile>/deps/<test>`): the nearest folder above it holding cargo's
/// `CACHEDIR.TAG`.
pub fn target_dir_of(exe: &Path) -> Option<PathBuf> {
    exe.ancestors()
        .skip(1)
        .find(|d| d.join("CACHEDIR.TAG").is_file())
        .map(Path::to_path_buf)
}

/// `target/ttfs-skips/` of the running binary's build.
pub fn skips_dir() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    target_dir_of(&exe).map(|t| t.join(SKIPS_DIR))
}

/// True when the variable `name` is set to 1.
fn set(name: &str) -> bool {
    std::env::var(name).is_ok_and(|v| v == "1")
}

/// The test in `group` (its file, `file!()`) cannot run here: `why` says in one line what is
/// missing and the command that installs it. Records and prints the line; panics with it when
/// `TTFS_REQUIRE_ALL=1` or one of `required_by` (a group's own variable, such as
/// `TTFS_REQUIRE_NETNS`) is 1.
pub fn skip(group: &str, why: &str, required_by: &[&str]) {
    let test = std::thread::current().name().unwrap_or("main").to_string();
    let required = std::iter::once(REQUIRE_ALL)
        .chain(required_by.iter().copied())
        .find(|v| set(v));
    let skip = Skip {
        group: group.to_string(),
        test,
        why: why.to_string(),
        required: required.is_some(),
    };
    if let Some(dir) = skips_dir() {
        if let Err(e) = skip.write_into(&dir) {
            eprintln!("cannot record the skip in {}: {e}", dir.display());
        }
    }
    match required {
        Some(var) => panic!("{why}; {var}=1 makes this a failure"),
        None => eprintln!("SKIPPED: {why}"),
    }
}

/// One skipped test, as recorded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skip {
    /// Its test file (`file!()`).
    pub group: String,
    /// The test's name.
    pub test: String,
    /// What is missing and the command that installs it, one line.
    pub why: String,
    /// A failure rather than a skip (`TTFS_REQUIRE_ALL=1` or the group's variable).
    pub required: bool,
}

impl Skip {
    fn file_name(&self) -> String {
        let slug: String = format!("{}--{}", self.group, self.test)
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
            .collect();
        format!("{slug}.txt")
    }

    fn text(&self) -> String {
        let one = |s: &str| s.replace(['\n', '\r'], " ");
        format!(
            "{}\n{}\n{}\n{}\n",
            one(&self.group),
            one(&self.test),
            if self.required { "required" } else { "skipped" },
            one(&self.why)
        )
    }

    fn parse(text: &str) -> Option<Skip> {
        let mut l = text.lines();
        Some(Skip {
            group: l.next()?.to_string(),
            test: l.next()?.to_string(),
            required: l.next()? == "required",
            why: l.next()?.to_string(),
        })
    }

    /// Writes this skip into `dir` (written whole: a temporary file renamed into place).
    pub fn write_into(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let name = self.file_name();
        let tmp = dir.join(format!(".{name}.{}", std::process::id()));
        std::fs::write(&tmp, self.text())?;
        std::fs::rename(&tmp, dir.join(name))
    }
}

/// The skips recorded in `dir`, by group and test (none when it does not exist).
pub fn read_skips(dir: &Path) -> Vec<Skip> {
    let mut skips: Vec<Skip> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".txt"))
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .filter_map(|e| std::fs::read_to_string(e.path()).ok())
        .filter_map(|t| Skip::parse(&t))
        .collect();
    skips.sort_by(|a, b| (&a.group, &a.test).cmp(&(&b.group, &b.test)));
    skips
}

/// The lines that end the test command: each group that did not run, how many of its tests,
/// and why. Empty when every test ran.
pub fn summary(skips: &[Skip]) -> Vec<String> {
    // (group, why) -> tests, in order of first appearance.
    let mut groups: Vec<(&str, &str, bool, usize)> = Vec::new();
    for s in skips {
        match groups
            .iter_mut()
            .find(|(g, w, _, _)| *g == s.group && *w == s.why)
        {
            Some(g) => {
                g.2 |= s.required;
                g.3 += 1;
            }
            None => groups.push((&s.group, &s.why, s.required, 1)),
        }
    }
    groups
        .into_iter()
        .map(|(group, why, required, n)| {
            format!(
                "  {group}: {n} test{} {}: {why}",
                if n == 1 { "" } else { "s" },
                if required {
                    "failed (required here)"
                } else {
                    "did not run"
                }
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("xtask-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn skips_are_read_back_and_summed_by_group_and_reason() {
        let d = tmp("skips");
        let qemu = "qemu-system-arm is not installed: `apt-get install qemu-system-arm`";
        for (group, test, why) in [
            ("tests/tests/pil.rs", "a", qemu),
            ("tests/tests/pil.rs", "b", qemu),
            ("pil/tests/agreement.rs", "c", qemu),
            (
                "tests/tests/run_log.rs",
                "d",
                "the Python package mcap\nis missing",
            ),
        ] {
            let s = Skip {
                group: group.into(),
                test: test.into(),
                why: why.into(),
                required: test == "d",
            };
            s.write_into(&d).unwrap();
            // Written again by another test process: still one record.
            s.write_into(&d).unwrap();
        }
        let skips = read_skips(&d);
        assert_eq!(skips.len(), 4);
        assert_eq!(skips[0].group, "pil/tests/agreement.rs");
        assert_eq!(skips[3].why, "the Python package mcap is missing");
        assert_eq!(
            summary(&skips),
            [
                format!("  pil/tests/agreement.rs: 1 test did not run: {qemu}"),
                format!("  tests/tests/pil.rs: 2 tests did not run: {qemu}"),
                "  tests/tests/run_log.rs: 1 test failed (required here): the Python package \
                 mcap is missing"
                    .to_string(),
            ]
        );
        assert!(read_skips(&d.join("none")).is_empty());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_target_folder_is_found_above_a_test_binary() {
        let d = tmp("target");
        std::fs::create_dir_all(d.join("release/deps")).unwrap();
        std::fs::write(
            d.join("CACHEDIR.TAG"),
            "Signature: 8a477f597d28d172789f06886806bc55",
        )
        .unwrap();
        assert_eq!(
            target_dir_of(&d.join("release/deps/pil-0123")),
            Some(d.clone())
        );
        assert_eq!(target_dir_of(&d.join("release/xtask")), Some(d.clone()));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
