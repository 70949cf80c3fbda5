//! report.md's processor-in-the-loop section, from pil.json.
use std::fmt::Write as _;

use serde_json::Value;

use super::super::num;

/// report.md's PIL section: memory of the part and the cost of a control step on it.
pub(super) fn pil_md(pil: &Value, restarts: u32) -> String {
    let mut md = String::from("\n## Processor in the loop\n\n");
    if pil.is_null() {
        md.push_str("The bridge wrote no pil.json (it failed before the firmware booted; see controller.log).\n");
        return md;
    }
    let n = |path: &[&str]| num(pil, path);
    let kb =
        |v: Option<f64>| v.map_or_else(|| "?".to_string(), |b| format!("{:.1} KiB", b / 1024.0));
    let int = |v: Option<f64>| v.map_or_else(|| "?".to_string(), |b| format!("{b:.0}"));
    let pct = |v: Option<f64>| v.map_or_else(|| "?".to_string(), |b| format!("{b:.2} %"));
    let _ = writeln!(
        md,
        "The control core as firmware on a Cortex-M4F (`{}`), one `Controller::step` per \
         state over the board's Ethernet.\n",
        pil["machine"].as_str().unwrap_or("?")
    );
    md.push_str("| memory | bytes | of the part |\n|---|---|---|\n");
    // A row of memory used against the part's limit: bytes, KiB, and the share of the limit.
    let used_of = |md: &mut String, what: &str, used: &str, limit: &str| {
        let (used, limit) = (n(&[used]), n(&[limit]));
        let _ = writeln!(
            md,
            "| {what} | {} ({}) | {} of {} |",
            int(used),
            kb(used),
            pct(used.zip(limit).map(|(a, b)| a / b * 100.0)),
            kb(limit)
        );
    };
    used_of(
        &mut md,
        "flash (text + rodata + data image)",
        "flash_bytes",
        "flash_limit_bytes",
    );
    let _ = writeln!(
        md,
        "| of which the embedded policies | {} ({}) | |",
        int(n(&["policy_bytes"])),
        kb(n(&["policy_bytes"]))
    );
    used_of(
        &mut md,
        "static RAM (data + bss)",
        "static_ram_bytes",
        "ram_limit_bytes",
    );
    let _ = writeln!(
        md,
        "| stack high-water (painted at boot, read after the run; {} of it at boot) | {} ({}) | of {} left for the stack |",
        int(n(&["stack_high_water_at_boot_bytes"])),
        int(n(&["stack_high_water_bytes"])),
        kb(n(&["stack_high_water_bytes"])),
        kb(n(&["stack_bytes"]))
    );
    let _ = writeln!(
        md,
        "\n| instructions per control step (`-icount shift=0`, resolution {}) | p50 | p99 | max |\n|---|---|---|---|",
        int(n(&["instruction_resolution"]))
    );
    let _ = writeln!(
        md,
        "| instructions | {} | {} | {} |",
        int(n(&["instructions_per_step", "p50"])),
        int(n(&["instructions_per_step", "p99"])),
        int(n(&["instructions_per_step", "max"]))
    );
    let _ = writeln!(
        md,
        "| share of the {} ms period at {} MHz, one cycle per instruction | {} | {} | {} |",
        int(n(&["period_ms"])),
        int(n(&["clock_mhz"])),
        pct(n(&["period_share_percent", "p50"])),
        pct(n(&["period_share_percent", "p99"])),
        pct(n(&["period_share_percent", "max"]))
    );
    if pil["filter_instructions_per_step"].is_object() {
        let _ = writeln!(
            md,
            "| of which the navigation filter | {} | {} | {} |",
            int(n(&["filter_instructions_per_step", "p50"])),
            int(n(&["filter_instructions_per_step", "p99"])),
            int(n(&["filter_instructions_per_step", "max"]))
        );
        let _ = writeln!(
            md,
            "| its share of the period | {} | {} | {} |",
            pct(n(&["filter_period_share_percent", "p50"])),
            pct(n(&["filter_period_share_percent", "p99"])),
            pct(n(&["filter_period_share_percent", "max"]))
        );
    }
    let target = n(&["share_target_percent"]);
    let max = n(&["period_share_percent", "max"]);
    if let (Some(t), Some(m)) = (target, max) {
        let _ = writeln!(
            md,
            "\nTarget: one step <= {t} % of the period; measured max {m:.2} % ({}).",
            if m <= t { "met" } else { "not met" }
        );
    }
    let _ = writeln!(
        md,
        "\nLink: {} steps answered, {} timeouts, {} refused answers; bad frames on the target {}, \
         on the bridge {}; bridge restarts {restarts}.",
        int(n(&["steps_answered"])),
        int(n(&["timeouts"])),
        int(n(&["refused_answers"])),
        pil["bad_frames_target"],
        pil["bad_frames_bridge"]
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pil_memory_table_gives_bytes_kib_and_the_share_of_the_part() {
        let pil = serde_json::json!({
            "machine": "netduinoplus2",
            "flash_bytes": 65536.0,
            "flash_limit_bytes": 1048576.0,
            "policy_bytes": 10240.0,
            "static_ram_bytes": 4096.0,
            "ram_limit_bytes": 131072.0,
        });
        let md = pil_md(&pil, 0);
        for row in [
            "| flash (text + rodata + data image) | 65536 (64.0 KiB) | 6.25 % of 1024.0 KiB |",
            "| of which the embedded policies | 10240 (10.0 KiB) | |",
            "| static RAM (data + bss) | 4096 (4.0 KiB) | 3.12 % of 128.0 KiB |",
        ] {
            assert!(md.contains(&format!("{row}\n")), "no row {row:?} in:\n{md}");
        }
        // A figure the bridge did not write reads "?", not 0.
        let md = pil_md(&serde_json::json!({ "flash_bytes": 65536.0 }), 0);
        assert!(
            md.contains("| flash (text + rodata + data image) | 65536 (64.0 KiB) | ? of ? |\n"),
            "{md}"
        );
    }
}
