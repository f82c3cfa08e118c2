//! `[[evaluation.tuning]]`: which settings were chosen by looking at
//! closed-loop or held-out results, and on which seeds. The seeds a run
//! reports its verdict on are its verdict seeds; a verdict seed that also
//! chose a setting makes the verdict in-sample, and the report says so.

use serde::Deserialize;
use serde_json::{json, Value};

use crate::sim::settings::{invalid, Checked};

/// One group of settings chosen on the same seeds.
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TuningEntry {
    /// Dotted scenario keys (`models.gp.base_feature`, `thresholds`).
    pub keys: Vec<String>,
    /// The seeds whose results they were chosen by.
    pub seeds: Vec<u64>,
    /// How (a sweep, a margin on the worst seed, ...).
    #[serde(default)]
    pub how: String,
}

/// Each entry names keys and seeds (that the keys exist is checked by the scenario).
pub fn check(entries: &[TuningEntry]) -> Checked {
    for (i, e) in entries.iter().enumerate() {
        if e.keys.is_empty() {
            return Err(invalid(&format!("evaluation.tuning[{i}].keys"), "expected the settings chosen, got none"));
        }
        if e.seeds.is_empty() {
            return Err(invalid(
                &format!("evaluation.tuning[{i}].seeds"),
                "expected the seeds they were chosen on, got none",
            ));
        }
    }
    Ok(())
}

/// Seeds as ranges: `7–11, 107–111`.
pub fn ranges(seeds: &[u64]) -> String {
    let mut s: Vec<u64> = seeds.to_vec();
    s.sort_unstable();
    s.dedup();
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let mut j = i;
        while j + 1 < s.len() && s[j + 1] == s[j] + 1 {
            j += 1;
        }
        out.push(match j - i {
            0 => s[i].to_string(),
            1 => format!("{}, {}", s[i], s[j]),
            _ => format!("{}–{}", s[i], s[j]),
        });
        i = j + 1;
    }
    out.join(", ")
}

/// One `[[evaluation.tuning]]` entry as reported.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Chosen {
    pub keys: Vec<String>,
    pub seeds: Vec<u64>,
    pub how: String,
}

/// `seeds.tuning`: the verdict's seeds, the tuning seeds, what was chosen
/// on which, and the verdict seeds among them.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TuningSummary {
    pub verdict_seeds: Vec<u64>,
    pub tuning_seeds: Vec<u64>,
    pub chosen: Vec<Chosen>,
    pub in_sample: Vec<u64>,
    pub stated: bool,
}

/// report.json `seeds.tuning`: the verdict seeds, the tuning seeds, what was
/// chosen on which, and the verdict seeds that chose something (`in_sample`).
pub fn summary(entries: &[TuningEntry], verdict: &[u64]) -> TuningSummary {
    let mut tuning: Vec<u64> = entries.iter().flat_map(|e| e.seeds.iter().copied()).collect();
    tuning.sort_unstable();
    tuning.dedup();
    let in_sample: Vec<u64> = verdict.iter().copied().filter(|s| tuning.contains(s)).collect();
    TuningSummary {
        verdict_seeds: verdict.to_vec(),
        tuning_seeds: tuning,
        chosen: entries
            .iter()
            .map(|e| Chosen { keys: e.keys.clone(), seeds: e.seeds.clone(), how: e.how.clone() })
            .collect(),
        in_sample,
        stated: !entries.is_empty(),
    }
}

/// The line under the verdict that says which seeds it is on and whether any chose a setting.
pub fn line(summary: &Value) -> Option<String> {
    let seeds = |v: &Value| -> Vec<u64> {
        v.as_array().map(|a| a.iter().filter_map(Value::as_u64).collect()).unwrap_or_default()
    };
    let verdict = seeds(&summary["verdict_seeds"]);
    if verdict.is_empty() {
        return None;
    }
    if summary["stated"] != json!(true) {
        return Some(format!(
            "seeds: verdict on {}; the scenario does not say which seeds its settings were chosen on ([[evaluation.tuning]])",
            ranges(&verdict)
        ));
    }
    let chosen: Vec<String> = summary["chosen"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|c| {
            let keys: Vec<&str> = c["keys"].as_array().into_iter().flatten().filter_map(Value::as_str).collect();
            format!("{} on {}", keys.join(", "), ranges(&seeds(&c["seeds"])))
        })
        .collect();
    let in_sample = seeds(&summary["in_sample"]);
    let head = if in_sample.is_empty() {
        format!("seeds: verdict on {}, none of which chose a setting", ranges(&verdict))
    } else {
        format!(
            "seeds: IN-SAMPLE: verdict on {}, of which {} also chose settings",
            ranges(&verdict),
            ranges(&in_sample)
        )
    };
    Some(format!("{head} (chosen on tuning seeds: {})", chosen.join("; ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(keys: &[&str], seeds: &[u64]) -> TuningEntry {
        TuningEntry { keys: keys.iter().map(|k| k.to_string()).collect(), seeds: seeds.to_vec(), how: String::new() }
    }

    #[test]
    fn the_seeds_line_says_whether_a_verdict_seed_chose_a_setting() {
        assert_eq!(ranges(&[11, 7, 8, 9, 10, 107, 109, 108, 3, 5, 6, 20, 21]), "3, 5–11, 20, 21, 107–109");
        let chosen = [entry(&["models.gp.hyper_rows"], &[7, 8, 9]), entry(&["thresholds"], &[107, 108])];
        let out = json!(summary(&chosen, &[301, 302, 303]));
        assert_eq!(out["tuning_seeds"], json!([7, 8, 9, 107, 108]));
        let l = line(&out).unwrap();
        assert!(
            l.contains("verdict on 301–303, none of which chose") && l.contains("models.gp.hyper_rows on 7–9"),
            "{l}"
        );
        assert!(l.contains("thresholds on 107, 108"), "{l}");
        let inside = json!(summary(&chosen, &[8, 9, 10]));
        assert_eq!(inside["in_sample"], json!([8, 9]));
        assert!(line(&inside).unwrap().contains("IN-SAMPLE") && line(&inside).unwrap().contains("of which 8, 9"));
        let none = json!(summary(&[], &[1]));
        assert!(line(&none).unwrap().contains("does not say"), "{}", line(&none).unwrap());
        assert!(check(&[entry(&[], &[1])]).is_err() && check(&[entry(&["seed"], &[])]).is_err());
    }
}
