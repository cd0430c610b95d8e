//! docs/cli.md against `--help`: every command has a section, every flag of a command's
//! `--help` is listed in its section (or under "Global options"), every flag listed exists,
//! and every environment variable `--help` names is documented.

mod common;

use std::collections::{BTreeMap, BTreeSet};

fn help(path: &[&str]) -> String {
    let out = common::las_vk().args(path).arg("--help").output().unwrap();
    assert!(out.status.success(), "{path:?} --help: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// The long flags of a `--help` text (option lines: `  -o, --out <OUT>` or `      --json`).
fn help_flags(text: &str) -> BTreeSet<String> {
    text.lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = if t.len() > 4 && t.starts_with('-') && t.as_bytes()[2] == b',' { &t[4..] } else { t };
            let name = t.strip_prefix("--")?;
            let name: String = name.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '-').collect();
            (l.starts_with("  ") && !name.is_empty()).then_some(name)
        })
        .filter(|n| n != "help" && n != "version")
        .collect()
}

/// The subcommands a `--help` text lists.
fn subcommands(text: &str) -> Vec<String> {
    text.lines()
        .skip_while(|l| *l != "Commands:")
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect()
}

/// `--flag` tokens of a string.
fn flags_in(s: &str) -> Vec<String> {
    s.match_indices("--")
        .map(|(i, _)| s[i + 2..].chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '-').collect::<String>())
        .filter(|n| !n.is_empty())
        .collect()
}

/// docs/cli.md: per `## ` section, the flags its list items define (the part of a `- ` item
/// before its description) and the section's text.
fn sections(doc: &str) -> BTreeMap<String, (BTreeSet<String>, String)> {
    let mut out: BTreeMap<String, (BTreeSet<String>, String)> = BTreeMap::new();
    let mut current = String::new();
    for line in doc.lines() {
        if let Some(title) = line.strip_prefix("## ") {
            current = title.trim().to_string();
            out.entry(current.clone()).or_default();
            continue;
        }
        let entry = out.entry(current.clone()).or_default();
        entry.1.push_str(line);
        entry.1.push('\n');
        if let Some(item) = line.strip_prefix("- `") {
            let head = ["`: ", "): "].iter().filter_map(|sep| item.find(sep)).min().map_or(item, |i| &item[..i]);
            entry.0.extend(flags_in(head).into_iter().filter(|n| n != "help" && n != "version"));
        }
    }
    out
}

#[test]
fn the_command_reference_lists_every_flag_of_every_command() {
    let doc = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/cli.md")).unwrap();
    let secs = sections(&doc);
    let top = help(&[]);
    let global = help_flags(&top);
    let (global_listed, _) = &secs["Global options"];
    assert_eq!(&global, global_listed, "docs/cli.md \"Global options\" against `las-vk --help`");
    let mut commands: Vec<Vec<String>> = subcommands(&top).into_iter().map(|c| vec![c]).collect();
    let mut checked = 0;
    while let Some(path) = commands.pop() {
        let p: Vec<&str> = path.iter().map(String::as_str).collect();
        let text = help(&p);
        let subs = subcommands(&text);
        if !subs.is_empty() {
            commands.extend(subs.into_iter().map(|s| [path.clone(), vec![s]].concat()));
            continue;
        }
        let title = format!("las-vk {}", path.join(" "));
        let (listed, body) = secs.get(&title).unwrap_or_else(|| panic!("docs/cli.md has no `## {title}` section"));
        // `tune` and `profile` take the options of `sample`, documented there.
        let mut known = listed.clone();
        if body.contains("Takes the options of\n`sample`") || body.contains("Takes the options of `sample`") {
            known.extend(secs["las-vk sample"].0.iter().cloned());
        }
        let flags = help_flags(&text);
        for f in flags.difference(&global) {
            assert!(known.contains(f), "docs/cli.md `## {title}` does not list --{f}");
        }
        for f in listed {
            assert!(flags.contains(f), "docs/cli.md `## {title}` lists --{f}, which `{title} --help` does not have");
        }
        for env in text.split("[env: ").skip(1).filter_map(|s| s.split('=').next()) {
            assert!(doc.contains(&format!("`{env}`")), "docs/cli.md does not document {env}");
        }
        checked += 1;
    }
    assert!(checked >= 15, "{checked} commands checked");
}
