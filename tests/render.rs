//! The renderer: well-formed SVG with one drawn body per link and object per
//! snapshot, bodies where the model puts them, forces to the stated scale,
//! one graph node per subgoal, a self-contained page — and, in headless
//! Chromium, an animation that plays without errors and a non-blank
//! screenshot.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use wholearm::render::{RenderError, RenderOptions, RenderedFile, render};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Scenario;
use wholearm_planner::model::Model;
use wholearm_planner::pipeline::{PlanRequest, plan_scenario};
use wholearm_verify::mode_verdict::ContactInterval;
use wholearm_verify::verifier::{Trajectory, rollout};
use wholearm_verify::{VerifyReport, VerifySettings, verify_plan};

// ---------------------------------------------------------------- fixtures

/// The paper task planned with its search (seed 1), its verify report and
/// Lemke rollout.
fn paper() -> &'static (Plan, VerifyReport, Trajectory) {
    static PAPER: OnceLock<(Plan, VerifyReport, Trajectory)> = OnceLock::new();
    PAPER.get_or_init(|| {
        let plan = plan_scenario(&Scenario::paper(), PlanRequest::Search, |_| {})
            .expect("the paper task is solved")
            .plan;
        let settings = VerifySettings::default();
        let verify = verify_plan(&plan, &settings);
        let traj = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, &settings);
        (plan, verify, traj)
    })
}

/// A plan from a given sequence (`plan --sequence`): no search report. The
/// paper task's second sequence found by seed 1 (grasp rank 8), which starts
/// with finger 1 sliding.
fn sequence_plan() -> &'static Plan {
    static PLAN: OnceLock<Plan> = OnceLock::new();
    PLAN.get_or_init(|| {
        let request = PlanRequest::Sequence {
            spec: "0:0.599:S1R2,0.599:1.201:R1R2,1.201:2:R1R2",
            grasp: 8,
            grasp_psi: None,
        };
        // The exact model: the sequence was found for it (the file's
        // uncertainty block would plan rolling inside a smaller cone).
        let scenario = Scenario {
            uncertainty: None,
            ..Scenario::paper()
        };
        plan_scenario(&scenario, request, |_| {})
            .expect("the sequence runs")
            .plan
    })
}

fn paper_files() -> &'static Vec<RenderedFile> {
    static FILES: OnceLock<Vec<RenderedFile>> = OnceLock::new();
    FILES.get_or_init(|| {
        let (plan, verify, traj) = paper();
        render(plan, Some(verify), &[("lemke", traj)], &RenderOptions::default()).expect("renders")
    })
}

fn file<'a>(files: &'a [RenderedFile], name: &str) -> &'a str {
    &files
        .iter()
        .find(|f| f.name == name)
        .unwrap_or_else(|| panic!("{name} is produced"))
        .contents
}

// ---------------------------------------------------- a minimal XML parser

/// An element: name, attributes, children (text is checked and dropped).
#[derive(Debug)]
struct Element {
    name: String,
    attrs: Vec<(String, String)>,
    children: Vec<Element>,
}

impl Element {
    fn attr(&self, k: &str) -> Option<&str> {
        self.attrs.iter().find(|(a, _)| a == k).map(|(_, v)| v.as_str())
    }
    fn has_class(&self, c: &str) -> bool {
        self.attr("class").is_some_and(|v| v.split_whitespace().any(|x| x == c))
    }
    /// All descendants (self included) with class `c`.
    fn find_class<'a>(&'a self, c: &str, out: &mut Vec<&'a Element>) {
        if self.has_class(c) {
            out.push(self);
        }
        for k in &self.children {
            k.find_class(c, out);
        }
    }
    fn count_class(&self, c: &str) -> usize {
        let mut v = Vec::new();
        self.find_class(c, &mut v);
        v.len()
    }
    fn num(&self, k: &str) -> f64 {
        self.attr(k)
            .unwrap_or_else(|| panic!("<{}> has {k}", self.name))
            .parse()
            .unwrap()
    }
}

/// Parse a well-formed XML document (one root; matched tags; quoted, unique
/// attributes; only the five named entities and numeric references).
fn parse_xml(text: &str) -> Result<Element, String> {
    let b = text.as_bytes();
    let mut i = 0;
    let mut stack: Vec<Element> = Vec::new();
    let mut root: Option<Element> = None;
    let check_text = |s: &str, at: usize| -> Result<(), String> {
        let mut rest = s;
        while let Some(p) = rest.find('&') {
            let tail = &rest[p + 1..];
            let end = tail.find(';').ok_or(format!("unterminated entity near byte {at}"))?;
            let ent = &tail[..end];
            let ok = matches!(ent, "amp" | "lt" | "gt" | "quot" | "apos")
                || (ent.starts_with("#x") && u32::from_str_radix(&ent[2..], 16).is_ok())
                || (ent.starts_with('#') && ent[1..].parse::<u32>().is_ok());
            if !ok {
                return Err(format!("unknown entity &{ent}; near byte {at}"));
            }
            rest = &tail[end + 1..];
        }
        if s.contains('<') {
            return Err(format!("stray '<' near byte {at}"));
        }
        Ok(())
    };
    while i < b.len() {
        if b[i] != b'<' {
            let j = text[i..].find('<').map_or(b.len(), |p| i + p);
            let t = &text[i..j];
            if stack.is_empty() && !t.trim().is_empty() {
                return Err(format!("text outside the root at byte {i}"));
            }
            check_text(t, i)?;
            i = j;
            continue;
        }
        if text[i..].starts_with("<?") {
            i += text[i..].find("?>").ok_or("unterminated <?")? + 2;
        } else if text[i..].starts_with("<!--") {
            i += text[i..].find("-->").ok_or("unterminated comment")? + 3;
        } else if text[i..].starts_with("</") {
            let end = i + text[i..].find('>').ok_or("unterminated end tag")?;
            let name = text[i + 2..end].trim();
            let el = stack.pop().ok_or(format!("</{name}> without an open element"))?;
            if el.name != name {
                return Err(format!("<{}> closed by </{name}>", el.name));
            }
            match stack.last_mut() {
                Some(p) => p.children.push(el),
                None if root.is_none() => root = Some(el),
                None => return Err("two roots".into()),
            }
            i = end + 1;
        } else {
            // Start tag: name, attributes, '>' or '/>'.
            let mut j = i + 1;
            while j < b.len() && !b[j].is_ascii_whitespace() && b[j] != b'>' && b[j] != b'/' {
                j += 1;
            }
            let name = text[i + 1..j].to_string();
            if name.is_empty() {
                return Err(format!("empty tag name at byte {i}"));
            }
            let mut attrs: Vec<(String, String)> = Vec::new();
            loop {
                while j < b.len() && b[j].is_ascii_whitespace() {
                    j += 1;
                }
                if j >= b.len() {
                    return Err("unterminated start tag".into());
                }
                if b[j] == b'>' || text[j..].starts_with("/>") {
                    break;
                }
                let k0 = j;
                while j < b.len() && b[j] != b'=' && !b[j].is_ascii_whitespace() {
                    j += 1;
                }
                let key = text[k0..j].to_string();
                if j >= b.len() || b[j] != b'=' {
                    return Err(format!("attribute {key} of <{name}> has no value"));
                }
                j += 1;
                let q = b[j];
                if q != b'"' && q != b'\'' {
                    return Err(format!("attribute {key} of <{name}> is not quoted"));
                }
                let v_end = j + 1 + text[j + 1..].find(q as char).ok_or("unterminated attribute")?;
                let value = text[j + 1..v_end].to_string();
                check_text(&value, j)?;
                if attrs.iter().any(|(a, _)| *a == key) {
                    return Err(format!("attribute {key} repeated on <{name}>"));
                }
                attrs.push((key, value));
                j = v_end + 1;
            }
            let el = Element {
                name,
                attrs,
                children: Vec::new(),
            };
            if b[j] == b'/' {
                match stack.last_mut() {
                    Some(p) => p.children.push(el),
                    None if root.is_none() => root = Some(el),
                    None => return Err("two roots".into()),
                }
                i = j + 2;
            } else {
                if stack.is_empty() && root.is_some() {
                    return Err("two roots".into());
                }
                stack.push(el);
                i = j + 1;
            }
        }
    }
    if let Some(open) = stack.last() {
        return Err(format!("<{}> is never closed", open.name));
    }
    root.ok_or_else(|| "no root element".into())
}

#[test]
fn xml_checker_rejects_broken_documents() {
    assert!(parse_xml("<a><b/></a>").is_ok());
    for bad in [
        "<a><b></a>",
        "<a>",
        "<a x=1/>",
        "<a/><b/>",
        "<a>&nbsp;</a>",
        "<a x=\"1\" x=\"2\"/>",
        "x<a/>",
    ] {
        assert!(parse_xml(bad).is_err(), "{bad} must be rejected");
    }
}

// ------------------------------------------------------------- SVG checks

#[test]
fn svgs_are_well_formed_xml() {
    let seq = render(sequence_plan(), None, &[], &RenderOptions::default()).unwrap();
    for files in [paper_files(), &seq] {
        for name in ["snapshots.svg", "graph.svg", "plots.svg"] {
            let root = parse_xml(file(files, name)).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(root.name, "svg", "{name}");
        }
    }
}

#[test]
fn one_body_per_link_and_object_per_snapshot() {
    let (plan, _, _) = paper();
    let model = Model::new(&plan.scenario);
    let root = parse_xml(file(paper_files(), "snapshots.svg")).unwrap();
    let mut snaps = Vec::new();
    root.find_class("snapshot", &mut snaps);
    assert!(
        snaps.len() >= RenderOptions::default().snapshot_count,
        "{} snapshots",
        snaps.len()
    );
    for s in &snaps {
        assert_eq!(s.count_class("link"), model.n_joints, "links in {:?}", s.attr("id"));
        assert_eq!(s.count_class("object"), 1);
        assert_eq!(s.count_class("palm"), 1);
        assert_eq!(
            s.count_class("link-rolling") + s.count_class("link-sliding") + s.count_class("link-free"),
            model.n_joints
        );
    }
    // Every switching time has a snapshot within one sample of it, marked.
    let sample = plan.states[1].t_s - plan.states[0].t_s;
    for seg in plan.segments.iter().skip(1) {
        assert!(
            snaps
                .iter()
                .any(|s| s.has_class("switching") && (s.num("data-t-s") - seg.t0_s).abs() <= sample),
            "no snapshot at the switch {}",
            seg.t0_s
        );
    }
    // The end and the start are drawn.
    let times: Vec<f64> = snaps.iter().map(|s| s.num("data-t-s")).collect();
    assert!(times.contains(&0.0));
    assert!(times.contains(&plan.scenario.task.duration_s));
}

#[test]
fn rolling_and_sliding_links_are_drawn_differently() {
    let files = render(sequence_plan(), None, &[], &RenderOptions::default()).unwrap();
    let root = parse_xml(file(&files, "snapshots.svg")).unwrap();
    let (mut rolling, mut sliding) = (Vec::new(), Vec::new());
    root.find_class("link-rolling", &mut rolling);
    root.find_class("link-sliding", &mut sliding);
    assert!(
        !rolling.is_empty() && !sliding.is_empty(),
        "S1R2 then R1R2 shows both kinds"
    );
    let w = |e: &Element| e.num("stroke-width");
    assert!(rolling.iter().all(|r| sliding.iter().all(|s| w(r) > 2.0 * w(s))));
    // In S1R2 (the first segment) finger 1's second link slides.
    assert!(
        sliding
            .iter()
            .all(|s| s.attr("data-finger") == Some("1") && s.attr("data-link") == Some("2"))
    );
}

/// Links are drawn where the planner's model puts them: each drawn link is
/// as long as the model's, the first links start at the finger bases, and
/// the first snapshot's object is at the plan's initial pose.
#[test]
fn bodies_are_where_the_model_puts_them() {
    let (plan, _, _) = paper();
    let model = Model::new(&plan.scenario);
    let root = parse_xml(file(paper_files(), "snapshots.svg")).unwrap();
    let ppm = root.num("data-px-per-m");
    let z_down = root.attr("data-z-down") == Some("true");
    assert!(z_down, "gravity is +z in the paper task: z is drawn down");
    let mut snaps = Vec::new();
    root.find_class("snapshot", &mut snaps);
    let first = snaps.iter().find(|s| s.num("data-t-s") == 0.0).unwrap();
    let mut links = Vec::new();
    first.find_class("link", &mut links);
    let mut bases = Vec::new();
    for l in &links {
        let (f, k): (usize, usize) = (
            l.attr("data-finger").unwrap().parse().unwrap(),
            l.attr("data-link").unwrap().parse().unwrap(),
        );
        let len_px = (l.num("x2") - l.num("x1")).hypot(l.num("y2") - l.num("y1"));
        let len = model.fingers[f - 1].links[k - 1].length;
        assert!(
            (len_px / ppm - len).abs() < 0.02 / ppm,
            "link {f}.{k}: {} m",
            len_px / ppm
        );
        if k == 1 {
            bases.push([l.num("x1"), l.num("y1")]);
        }
    }
    // Finger bases are a palm length apart, level with each other.
    let palm = (model.palm[1][0] - model.palm[0][0]).hypot(model.palm[1][1] - model.palm[0][1]);
    let d = (bases[1][0] - bases[0][0]).hypot(bases[1][1] - bases[0][1]);
    assert!((d / ppm - palm).abs() < 0.02 / ppm);
    // The object's centre is at the plan's initial pose relative to the palm.
    let mut palm_el = Vec::new();
    first.find_class("palm", &mut palm_el);
    let mut obj = Vec::new();
    first.find_class("object", &mut obj);
    let (o, p) = (obj[0], palm_el[0]);
    let q = plan.states[0].state.object;
    let dx = (o.num("cx") - p.num("x1")) / ppm;
    let dz = (o.num("cy") - p.num("y1")) / ppm;
    assert!((dx - (q[0] - model.palm[0][0])).abs() < 1e-3, "{dx}");
    assert!((dz - (q[1] - model.palm[0][1])).abs() < 1e-3, "{dz}");
    assert!((o.num("rx") / ppm - model.object.a).abs() < 1e-3);
}

/// Arrow length = |f| × the scale stated on the picture.
#[test]
fn forces_are_drawn_to_the_stated_scale() {
    let root = parse_xml(file(paper_files(), "snapshots.svg")).unwrap();
    let ppm = root.num("data-px-per-m");
    let scale = root.num("data-force-scale-m-per-n");
    let mut arrows = Vec::new();
    root.find_class("force", &mut arrows);
    assert!(!arrows.is_empty());
    assert!(
        arrows.iter().all(|a| a.children.iter().any(|c| c.name == "title")),
        "each arrow states its force"
    );
    // Against the plan's first sample.
    let (plan, _, _) = paper();
    let mut snaps = Vec::new();
    root.find_class("snapshot", &mut snaps);
    let first = snaps.iter().find(|s| s.num("data-t-s") == 0.0).unwrap();
    let mut arrows = Vec::new();
    first.find_class("force", &mut arrows);
    assert_eq!(arrows.len(), plan.states[0].contacts.len());
    for (a, c) in arrows.iter().zip(&plan.states[0].contacts) {
        let line = a.children.iter().find(|c| c.name == "line").unwrap();
        let head = a.children.iter().find(|c| c.name == "polygon").unwrap();
        let tip: Vec<f64> = head
            .attr("points")
            .unwrap()
            .split([' ', ','])
            .take(2)
            .map(|v| v.parse().unwrap())
            .collect();
        let len_m = (tip[0] - line.num("x1")).hypot(tip[1] - line.num("y1")) / ppm;
        let f = c.f_n.hypot(c.f_t);
        assert!(
            (len_m / scale - f).abs() < 0.05 / (ppm * scale),
            "{} N drawn as {} N",
            f,
            len_m / scale
        );
    }
}

#[test]
fn graph_has_one_node_per_subgoal() {
    let (plan, _, _) = paper();
    let search = plan.search.as_ref().expect("the plan holds its search report");
    let files = paper_files();
    let root = parse_xml(file(files, "graph.svg")).unwrap();
    assert_eq!(root.count_class("graph-node"), search.graph.nodes.len());
    assert_eq!(root.count_class("graph-edge"), search.graph.edges.len());
    let chosen = &search.sequences[search.chosen.unwrap()];
    let mut nodes = Vec::new();
    root.find_class("graph-node", &mut nodes);
    let highlighted: Vec<usize> = nodes
        .iter()
        .filter(|n| n.has_class("chosen"))
        .map(|n| n.attr("id").unwrap().trim_start_matches("node-").parse().unwrap())
        .collect();
    assert_eq!(highlighted, chosen.nodes);
    // Labels carry the node's time and mode; edges their switching order.
    for (el, node) in nodes.iter().zip(&search.graph.nodes) {
        assert_eq!(el.num("data-t-s"), node.t_s);
        assert_eq!(el.attr("data-mode"), Some(node.mode.to_string().as_str()));
    }
    let mut edges = Vec::new();
    root.find_class("graph-edge", &mut edges);
    for (el, e) in edges.iter().zip(&search.graph.edges) {
        assert_eq!(el.num("data-order") as usize, e.order);
    }
    let dot = file(files, "graph.dot");
    assert!(dot.starts_with("// ") && dot.contains("digraph contact_modes {"));
    let dot_nodes = dot
        .lines()
        .filter(|l| l.trim_start().starts_with('n') && l.contains("[label="))
        .count();
    // The search's edges (the refined plan's row, `r0 -> r1 …`, is apart).
    let dot_edges = dot
        .lines()
        .filter(|l| l.contains(" -> ") && l.trim_start().starts_with('n'))
        .count();
    assert_eq!(dot_nodes - dot_edges, search.graph.nodes.len());
    assert_eq!(dot_edges, search.graph.edges.len());
}

#[test]
fn plan_without_search_gets_its_segments_as_graph() {
    let plan = sequence_plan();
    assert!(plan.search.is_none());
    let files = render(plan, None, &[], &RenderOptions::default()).unwrap();
    let root = parse_xml(file(&files, "graph.svg")).unwrap();
    assert_eq!(root.count_class("graph-node"), plan.segments.len() + 1);
    assert_eq!(root.count_class("graph-edge"), plan.segments.len());
    assert_eq!(root.count_class("chosen"), 2 * plan.segments.len() + 2); // nodes, edges, sequence line
}

#[test]
fn html_is_self_contained_and_embeds_every_view() {
    let (plan, _, _) = paper();
    let html = file(paper_files(), "index.html");
    for banned in [
        "<script src",
        "<link",
        "<img",
        "<iframe",
        "@import",
        "url(",
        "https://",
        "fetch(",
    ] {
        assert!(!html.contains(banned), "index.html contains {banned}");
    }
    // The only http:// strings are XML namespace names, never fetched.
    for (i, _) in html.match_indices("http://") {
        assert!(html[i..].starts_with("http://www.w3.org/"), "{}", &html[i..i + 40]);
    }
    let start = html.find("id=\"render-data\">").unwrap() + "id=\"render-data\">".len();
    let end = start + html[start..].find("</script>").unwrap();
    let data: serde_json::Value = serde_json::from_str(&html[start..end]).unwrap();
    let views = data["views"].as_array().unwrap();
    assert_eq!(views.len(), 2);
    assert_eq!(views[0]["name"], "plan");
    assert_eq!(views[1]["name"], "lemke");
    let times = data["times"].as_array().unwrap();
    assert_eq!(times.first().unwrap().as_f64(), Some(0.0));
    assert_eq!(times.last().unwrap().as_f64(), Some(plan.scenario.task.duration_s));
    for v in views {
        assert_eq!(v["frames"].as_array().unwrap().len(), times.len());
    }
    for part in [
        "id=\"play\"",
        "id=\"slider\"",
        "class=\"snapshots\"",
        "class=\"graph\"",
        "id=\"verify\"",
    ] {
        assert!(html.contains(part), "index.html lacks {part}");
    }
}

#[test]
fn same_input_same_files() {
    let (plan, verify, traj) = paper();
    let again = render(plan, Some(verify), &[("lemke", traj)], &RenderOptions::default()).unwrap();
    assert_eq!(&again, paper_files());
}

#[test]
fn bad_options_and_rollouts_are_errors() {
    let plan = sequence_plan();
    let o = RenderOptions {
        snapshot_count: 1,
        ..RenderOptions::default()
    };
    assert!(matches!(render(plan, None, &[], &o), Err(RenderError::Option { .. })));
    let o = RenderOptions {
        force_scale_m_per_n: Some(f64::NAN),
        ..RenderOptions::default()
    };
    assert!(matches!(render(plan, None, &[], &o), Err(RenderError::Option { .. })));
    let mut traj = rollout(
        &plan.scenario,
        &plan.initial_state,
        &plan.tau[..10],
        plan.dt_s,
        &VerifySettings::default(),
    );
    traj.states[3].joint_angles_rad.pop();
    let e = render(plan, None, &[("short", &traj)], &RenderOptions::default()).unwrap_err();
    assert!(e.to_string().contains("short"), "{e}");
}

#[test]
fn a_rollout_that_stops_early_is_drawn_as_far_as_it_goes() {
    let plan = sequence_plan();
    let traj = rollout(
        &plan.scenario,
        &plan.initial_state,
        &plan.tau[..100],
        plan.dt_s,
        &VerifySettings::default(),
    );
    let files = render(plan, None, &[("partial", &traj)], &RenderOptions::default()).unwrap();
    assert!(file(&files, "index.html").contains("stopped at 0.100 s"));
    parse_xml(file(&files, "plots.svg")).unwrap();
}

// ---------------------------------------------------------- the browser

fn chromium() -> Option<PathBuf> {
    let p = std::env::var_os("CHROMIUM").map_or_else(|| PathBuf::from("/usr/bin/chromium"), PathBuf::from);
    p.exists().then_some(p)
}

/// Run chromium headless on `url` with `extra` flags, killing it after 120 s.
fn run_chromium(exe: &Path, profile: &Path, extra: &[String], url: &str) -> (String, String) {
    let mut cmd = Command::new(exe);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .args(extra)
    .arg(url)
    // Files, not pipes: a dumped DOM is larger than a pipe's buffer.
    .stdout(Stdio::from(std::fs::File::create(profile.join("stdout.txt")).unwrap()))
    .stderr(Stdio::from(std::fs::File::create(profile.join("stderr.txt")).unwrap()));
    let mut child = cmd.spawn().expect("chromium starts");
    let started = Instant::now();
    loop {
        if child.try_wait().expect("chromium can be waited for").is_some() {
            break;
        }
        if started.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("chromium did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let read = |name: &str| String::from_utf8_lossy(&std::fs::read(profile.join(name)).unwrap()).into_owned();
    (read("stdout.txt"), read("stderr.txt"))
}

/// The value of attribute `name` on the first `<body` tag of `dom`.
fn body_attr(dom: &str, name: &str) -> Option<String> {
    let start = dom.find("<body")?;
    let tag = &dom[start..start + dom[start..].find('>')?];
    let key = format!("{name}=\"");
    let i = tag.find(&key)? + key.len();
    Some(tag[i..i + tag[i..].find('"')?].to_string())
}

#[test]
fn browser_plays_the_animation_without_errors() {
    let Some(exe) = chromium() else {
        if std::env::var_os("CI").is_some() {
            panic!(
                "chromium is not installed (CI is set): .ci/run installs the Debian packages chromium and chromium-driver"
            );
        }
        eprintln!("skipped: /usr/bin/chromium is not installed (install chromium, or set CHROMIUM)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    for f in paper_files() {
        std::fs::write(dir.path().join(&f.name), &f.contents).unwrap();
    }
    let page = dir.path().join("index.html");
    let url = format!("file://{}", page.display());
    // Plays: the slider moves while the page runs for 3 s of virtual time.
    let profile = tempfile::tempdir().unwrap();
    let (dom, stderr) = run_chromium(
        &exe,
        profile.path(),
        &["--virtual-time-budget=3000".into(), "--dump-dom".into()],
        &format!("{url}#autoplay"),
    );
    assert!(dom.contains("id=\"slider\""), "no DOM dumped; stderr:\n{stderr}");
    assert_eq!(
        body_attr(&dom, "data-errors").as_deref(),
        Some("0"),
        "errors: {:?}",
        body_attr(&dom, "data-error-messages")
    );
    assert!(!stderr.contains("Uncaught"), "{stderr}");
    let played: usize = body_attr(&dom, "data-played").unwrap().parse().unwrap();
    assert!(played >= 10, "only {played} frames played");
    assert_eq!(body_attr(&dom, "data-playing").as_deref(), Some("true"));
    let frame: usize = body_attr(&dom, "data-frame").unwrap().parse().unwrap();
    let slider_frame = {
        let i = dom.find("id=\"slider\"").unwrap();
        let tag_start = dom[..i].rfind('<').unwrap();
        let tag = &dom[tag_start..tag_start + dom[tag_start..].find('>').unwrap()];
        let k = tag.find("data-frame=\"").unwrap() + "data-frame=\"".len();
        tag[k..k + tag[k..].find('"').unwrap()].parse::<usize>().unwrap()
    };
    assert_eq!(frame, slider_frame);
    assert!(frame > 0, "the slider did not move");
    // Without #autoplay it stays at the first frame.
    let profile = tempfile::tempdir().unwrap();
    let (dom, _) = run_chromium(
        &exe,
        profile.path(),
        &["--virtual-time-budget=1000".into(), "--dump-dom".into()],
        &url,
    );
    assert_eq!(body_attr(&dom, "data-frame").as_deref(), Some("0"));
    assert_eq!(body_attr(&dom, "data-errors").as_deref(), Some("0"));
    // A screenshot is not blank.
    let shot = dir.path().join("shot.png");
    let profile = tempfile::tempdir().unwrap();
    let (_, stderr) = run_chromium(
        &exe,
        profile.path(),
        &[
            format!("--screenshot={}", shot.display()),
            "--window-size=1200,900".into(),
            "--virtual-time-budget=500".into(),
        ],
        &url,
    );
    let png = std::fs::read(&shot).unwrap_or_else(|e| panic!("no screenshot ({e}); stderr:\n{stderr}"));
    let img = decode_png(&png).expect("the screenshot decodes");
    assert_eq!((img.width, img.height), (1200, 900));
    let stats = pixel_stats(&img);
    assert!(stats.distinct_colours > 50, "{stats:?}");
    assert!(stats.non_background > 0.05, "{stats:?}");
    assert!(stats.luma_std > 10.0, "{stats:?}");
}

// ------------------------------------------------ a minimal PNG decoder

struct Image {
    width: usize,
    height: usize,
    /// RGB(A) rows, unfiltered.
    pixels: Vec<u8>,
    channels: usize,
}

#[derive(Debug)]
struct PixelStats {
    distinct_colours: usize,
    /// Fraction of pixels unlike the most common one.
    non_background: f64,
    luma_std: f64,
}

fn pixel_stats(img: &Image) -> PixelStats {
    let mut counts = std::collections::HashMap::new();
    let mut luma = Vec::with_capacity(img.width * img.height);
    for p in img.pixels.chunks(img.channels) {
        let key = u32::from_be_bytes([p[0], p[1], p[2], 0]);
        *counts.entry(key).or_insert(0usize) += 1;
        luma.push(0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64);
    }
    let total = luma.len() as f64;
    let background = counts.values().copied().max().unwrap_or(0) as f64;
    let mean = luma.iter().sum::<f64>() / total;
    let var = luma.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / total;
    PixelStats {
        distinct_colours: counts.len(),
        non_background: 1.0 - background / total,
        luma_std: var.sqrt(),
    }
}

/// Decode an 8-bit, non-interlaced RGB or RGBA PNG.
fn decode_png(data: &[u8]) -> Result<Image, String> {
    if data.len() < 8 || &data[..8] != b"\x89PNG\r\n\x1a\n" {
        return Err("not a PNG".into());
    }
    let mut i = 8;
    let (mut width, mut height, mut channels) = (0, 0, 0);
    let mut idat = Vec::new();
    while i + 8 <= data.len() {
        let len = u32::from_be_bytes(data[i..i + 4].try_into().unwrap()) as usize;
        let kind = &data[i + 4..i + 8];
        let body = data.get(i + 8..i + 8 + len).ok_or("truncated chunk")?;
        match kind {
            b"IHDR" => {
                width = u32::from_be_bytes(body[0..4].try_into().unwrap()) as usize;
                height = u32::from_be_bytes(body[4..8].try_into().unwrap()) as usize;
                let (depth, colour, interlace) = (body[8], body[9], body[12]);
                channels = match colour {
                    2 => 3,
                    6 => 4,
                    c => return Err(format!("colour type {c} not handled")),
                };
                if depth != 8 || interlace != 0 {
                    return Err(format!("depth {depth}, interlace {interlace} not handled"));
                }
            }
            b"IDAT" => idat.extend_from_slice(body),
            b"IEND" => break,
            _ => {}
        }
        i += 12 + len;
    }
    if idat.len() < 2 {
        return Err("no image data".into());
    }
    let raw = inflate(&idat[2..])?; // skip the zlib header
    let stride = width * channels;
    if raw.len() < height * (stride + 1) {
        return Err(format!(
            "{} bytes of pixels, expected {}",
            raw.len(),
            height * (stride + 1)
        ));
    }
    let mut pixels = vec![0u8; height * stride];
    for y in 0..height {
        let filter = raw[y * (stride + 1)];
        let line = &raw[y * (stride + 1) + 1..(y + 1) * (stride + 1)];
        for x in 0..stride {
            let a = if x >= channels {
                pixels[y * stride + x - channels] as i32
            } else {
                0
            };
            let b = if y > 0 { pixels[(y - 1) * stride + x] as i32 } else { 0 };
            let c = if x >= channels && y > 0 {
                pixels[(y - 1) * stride + x - channels] as i32
            } else {
                0
            };
            let pred = match filter {
                0 => 0,
                1 => a,
                2 => b,
                3 => (a + b) / 2,
                4 => {
                    let p = a + b - c;
                    let (pa, pb, pc) = ((p - a).abs(), (p - b).abs(), (p - c).abs());
                    if pa <= pb && pa <= pc {
                        a
                    } else if pb <= pc {
                        b
                    } else {
                        c
                    }
                }
                f => return Err(format!("filter {f}")),
            };
            pixels[y * stride + x] = (line[x] as i32 + pred) as u8;
        }
    }
    Ok(Image {
        width,
        height,
        pixels,
        channels,
    })
}

struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
    buf: u32,
    n: u32,
}

impl Bits<'_> {
    fn get(&mut self, need: u32) -> Result<u32, String> {
        while self.n < need {
            let byte = *self.data.get(self.pos).ok_or("deflate stream ends early")?;
            self.pos += 1;
            self.buf |= (byte as u32) << self.n;
            self.n += 8;
        }
        let v = if need == 0 { 0 } else { self.buf & ((1u32 << need) - 1) };
        self.buf = if need >= 32 { 0 } else { self.buf >> need };
        self.n -= need;
        Ok(v)
    }
}

/// A canonical Huffman code: codes per length, symbols in code order.
struct Huffman {
    counts: [u16; 16],
    symbols: Vec<u16>,
}

impl Huffman {
    fn new(lengths: &[u8]) -> Huffman {
        let mut counts = [0u16; 16];
        for &l in lengths {
            counts[l as usize] += 1;
        }
        counts[0] = 0;
        let mut offs = [0u16; 16];
        for l in 1..15 {
            offs[l + 1] = offs[l] + counts[l];
        }
        let mut symbols = vec![0u16; lengths.len()];
        for (s, &l) in lengths.iter().enumerate() {
            if l != 0 {
                symbols[offs[l as usize] as usize] = s as u16;
                offs[l as usize] += 1;
            }
        }
        Huffman { counts, symbols }
    }

    fn decode(&self, bits: &mut Bits) -> Result<u16, String> {
        let (mut code, mut first, mut index) = (0i32, 0i32, 0i32);
        for len in 1..16 {
            code |= bits.get(1)? as i32;
            let count = self.counts[len] as i32;
            if code - first < count {
                return Ok(self.symbols[(index + code - first) as usize]);
            }
            index += count;
            first = (first + count) << 1;
            code <<= 1;
        }
        Err("bad Huffman code".into())
    }
}

/// Inflate a raw DEFLATE stream (RFC 1951).
fn inflate(data: &[u8]) -> Result<Vec<u8>, String> {
    const LBASE: [u16; 29] = [
        3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227,
        258,
    ];
    const LEXT: [u8; 29] = [
        0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0,
    ];
    const DBASE: [u16; 30] = [
        1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385, 513, 769, 1025, 1537, 2049, 3073, 4097,
        6145, 8193, 12289, 16385, 24577,
    ];
    const DEXT: [u8; 30] = [
        0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13,
    ];
    const ORDER: [usize; 19] = [16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15];
    let mut bits = Bits {
        data,
        pos: 0,
        buf: 0,
        n: 0,
    };
    let mut out: Vec<u8> = Vec::new();
    loop {
        let last = bits.get(1)?;
        match bits.get(2)? {
            0 => {
                bits.buf = 0;
                bits.n = 0;
                let p = bits.pos;
                let len = u16::from_le_bytes([data[p], data[p + 1]]) as usize;
                out.extend_from_slice(data.get(p + 4..p + 4 + len).ok_or("stored block ends early")?);
                bits.pos = p + 4 + len;
            }
            kind @ (1 | 2) => {
                let (lit, dist) = if kind == 1 {
                    let mut l = [0u8; 288];
                    l[..144].fill(8);
                    l[144..256].fill(9);
                    l[256..280].fill(7);
                    l[280..].fill(8);
                    (Huffman::new(&l), Huffman::new(&[5u8; 30]))
                } else {
                    let hlit = bits.get(5)? as usize + 257;
                    let hdist = bits.get(5)? as usize + 1;
                    let hclen = bits.get(4)? as usize + 4;
                    let mut cl = [0u8; 19];
                    for &o in ORDER.iter().take(hclen) {
                        cl[o] = bits.get(3)? as u8;
                    }
                    let clh = Huffman::new(&cl);
                    let mut lengths = Vec::with_capacity(hlit + hdist);
                    while lengths.len() < hlit + hdist {
                        match clh.decode(&mut bits)? {
                            s @ 0..=15 => lengths.push(s as u8),
                            16 => {
                                let prev = *lengths.last().ok_or("repeat with no previous length")?;
                                for _ in 0..3 + bits.get(2)? {
                                    lengths.push(prev);
                                }
                            }
                            17 => lengths.extend(std::iter::repeat_n(0, 3 + bits.get(3)? as usize)),
                            _ => lengths.extend(std::iter::repeat_n(0, 11 + bits.get(7)? as usize)),
                        }
                    }
                    (Huffman::new(&lengths[..hlit]), Huffman::new(&lengths[hlit..]))
                };
                loop {
                    let sym = lit.decode(&mut bits)? as usize;
                    if sym < 256 {
                        out.push(sym as u8);
                    } else if sym == 256 {
                        break;
                    } else {
                        let k = sym - 257;
                        let len = *LBASE.get(k).ok_or("bad length code")? as usize + bits.get(LEXT[k] as u32)? as usize;
                        let d = dist.decode(&mut bits)? as usize;
                        let back =
                            *DBASE.get(d).ok_or("bad distance code")? as usize + bits.get(DEXT[d] as u32)? as usize;
                        if back > out.len() {
                            return Err("distance too far back".into());
                        }
                        let start = out.len() - back;
                        for j in 0..len {
                            out.push(out[start + j]);
                        }
                    }
                }
            }
            _ => return Err("reserved block type".into()),
        }
        if last == 1 {
            return Ok(out);
        }
    }
}

#[test]
fn png_decoder_reads_a_stored_block_image() {
    // A 2×1 RGB image, filter 0, in one stored deflate block.
    let raw = [0u8, 255, 0, 0, 0, 0, 255];
    let mut z = vec![0x78, 0x01, 0x01, raw.len() as u8, 0, !(raw.len() as u8), 0xff];
    z.extend_from_slice(&raw);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let chunk = |png: &mut Vec<u8>, kind: &[u8], body: &[u8]| {
        png.extend_from_slice(&(body.len() as u32).to_be_bytes());
        png.extend_from_slice(kind);
        png.extend_from_slice(body);
        png.extend_from_slice(&[0; 4]); // CRC not checked
    };
    chunk(&mut png, b"IHDR", &[0, 0, 0, 2, 0, 0, 0, 1, 8, 2, 0, 0, 0]);
    chunk(&mut png, b"IDAT", &z);
    chunk(&mut png, b"IEND", &[]);
    let img = decode_png(&png).unwrap();
    assert_eq!((img.width, img.height, img.channels), (2, 1, 3));
    assert_eq!(img.pixels, vec![255, 0, 0, 0, 0, 255]);
    let s: HashSet<&[u8]> = img.pixels.chunks(3).collect();
    assert_eq!(s.len(), 2);
}

#[test]
fn snapshot_labels_name_the_modes_on_both_sides_and_subgoals_are_not_switches() {
    // The paper plan: the label at the switching time names the segment
    // modes before and after it, even when the sample drawn lies just
    // before the switch and is still in the first mode.
    let (plan, _, _) = paper();
    let svg = file(paper_files(), "snapshots.svg");
    for w in plan.segments.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        assert_ne!(a.mode, b.mode);
        let label = format!(">{} → {} (switch at {:.3} s)<", a.mode, b.mode, b.t0_s);
        assert!(svg.contains(&label), "no {label}");
    }
    // A boundary between two segments of the same mode is a subgoal.
    let plan = sequence_plan();
    let files = render(plan, None, &[], &RenderOptions::default()).unwrap();
    let svg = file(&files, "snapshots.svg");
    let same = plan
        .segments
        .windows(2)
        .find(|w| w[0].mode == w[1].mode)
        .expect("an R1R2 → R1R2 boundary");
    let label = format!(">{} (subgoal at {:.3} s)<", same[1].mode, same[1].t0_s);
    assert!(svg.contains(&label), "no {label}");
    assert!(!svg.contains(&format!("{} → {} (switch", same[0].mode, same[1].mode)));
}

/// Boxes of the `<text>` elements of a plotters SVG (content on the lines
/// after the tag), estimated at 0.6 em per character; `dy="0.76em"` puts
/// the top of the text at `y`.
fn plot_text_boxes(svg: &str) -> Vec<([f64; 4], String)> {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find("<text ") {
        rest = &rest[i..];
        let end = rest.find('>').unwrap();
        let tag = &rest[..end];
        let close = rest.find("</text>").unwrap();
        let content = rest[end + 1..close].trim().to_string();
        let get = |k: &str| -> f64 {
            let key = format!(" {k}=\"");
            let j = tag.find(&key).unwrap() + key.len();
            tag[j..j + tag[j..].find('"').unwrap()].parse().unwrap()
        };
        if !tag.contains("rotate(") {
            let (x, y, size) = (get("x"), get("y"), get("font-size"));
            let w = content.chars().count() as f64 * 0.6 * size;
            let x0 = if tag.contains("text-anchor=\"middle\"") {
                x - 0.5 * w
            } else if tag.contains("text-anchor=\"end\"") {
                x - w
            } else {
                x
            };
            out.push(([x0, y, x0 + w, y + size], content));
        }
        rest = &rest[close..];
    }
    out
}

#[test]
fn plot_legends_and_labels_cover_no_data() {
    let svg = file(paper_files(), "plots.svg");
    // Data lines: the series' colours (not axes, mesh or switching verticals).
    let data_colours = [
        "#1F4E9A", "#D9480F", "#2E7D32", "#8E24AA", "#00838F", "#C2185B", "#795548", "#787878",
    ];
    let mut points = Vec::new();
    for line in svg.lines().filter(|l| l.starts_with("<polyline")) {
        if !data_colours.iter().any(|c| line.contains(&format!("stroke=\"{c}\""))) {
            continue;
        }
        let pts = line.split("points=\"").nth(1).unwrap().split('"').next().unwrap();
        for p in pts.split_whitespace() {
            let (x, y) = p.split_once(',').unwrap();
            points.push((x.parse::<f64>().unwrap(), y.parse::<f64>().unwrap()));
        }
    }
    assert!(points.len() > 1000, "{} data points", points.len());
    let boxes = plot_text_boxes(svg);
    for label in ["f_N, plan", "f_N, lemke", "θ 1.1, lemke", "τ finger 1 joint 1"] {
        assert!(boxes.iter().any(|(_, t)| t == label), "legend entry {label}");
    }
    let mut covered = Vec::new();
    for (b, t) in &boxes {
        let n = points
            .iter()
            .filter(|(x, y)| *x > b[0] && *x < b[2] && *y > b[1] && *y < b[3])
            .count();
        if n > 0 {
            covered.push(format!("{t:?} covers {n} data points"));
        }
    }
    assert!(covered.is_empty(), "{covered:#?}");
}

#[test]
fn plots_show_the_rollout_beside_the_plan() {
    let svg = file(paper_files(), "plots.svg");
    for title in [
        "joint angles θ (solid: plan, dashed: rollouts)",
        "friction margin 1 − max |f_T|/(μ f_N)",
        "smallest principal minor of A (21), realised mode",
        "contact forces on the object, finger 1 link 1 (dashed: realised)",
    ] {
        assert!(svg.contains(title), "no panel {title}");
    }
}

/// The lemke view's frames of a rendered plan.
fn lemke_frames(files: &[RenderedFile]) -> Vec<serde_json::Value> {
    let html = file(files, "index.html");
    let start = html.find("id=\"render-data\">").unwrap() + "id=\"render-data\">".len();
    let end = start + html[start..].find("</script>").unwrap();
    let data: serde_json::Value = serde_json::from_str(&html[start..end].replace("<\\/", "</")).unwrap();
    let lemke = data["views"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["name"] == "lemke")
        .expect("the lemke view")
        .clone();
    lemke["frames"].as_array().unwrap().clone()
}

/// The lemke view of `files` flags a contact unplanned only near (within a
/// frame's 10 ms) the verifier's unplanned intervals `unplanned`, and in every
/// interval that holds a frame.
fn assert_flags_follow_unplanned_intervals(files: &[RenderedFile], unplanned: &[ContactInterval]) {
    let contacts = |f: &serde_json::Value| f["c"].as_array().unwrap().clone();
    // Per unplanned interval: frames inside it, and flagged frames (a frame
    // samples one instant: one on an interval's edge may fall either side).
    let mut frames_inside = vec![0usize; unplanned.len()];
    let mut flagged = vec![0usize; unplanned.len()];
    for f in lemke_frames(files) {
        let t = f["t"].as_f64().unwrap();
        for (i, u) in unplanned.iter().enumerate() {
            frames_inside[i] += usize::from((u.t0_s..u.t1_s).contains(&t));
        }
        for c in contacts(&f) {
            assert_eq!(c.as_array().unwrap().len(), 7);
            if c[6] == 1 {
                let near = unplanned.iter().position(|u| t >= u.t0_s - 0.01 && t <= u.t1_s + 0.01);
                let Some(i) = near else {
                    panic!("an unplanned contact flagged at {t} s, outside {unplanned:?}");
                };
                flagged[i] += 1;
            }
        }
    }
    assert!(
        frames_inside.iter().zip(&flagged).all(|(&n, &f)| n == 0 || f > 0),
        "flagged {flagged:?}, frames inside {frames_inside:?}, per unplanned interval"
    );
}

#[test]
fn lemke_view_draws_realised_forces_and_marks_unplanned_contacts() {
    let contacts = |f: &serde_json::Value| f["c"].as_array().unwrap().clone();
    // Realised forces are drawn in every frame the rollout has contacts; the
    // paper plan's rollout touches link 1.1 2 ms before the planned switch
    // and the palm 1 ms before the end: only there may a contact be flagged.
    let frames = lemke_frames(paper_files());
    assert!(
        frames.iter().all(|f| !contacts(f).is_empty()),
        "a lemke frame without forces"
    );
    let (_, paper_verify, _) = paper();
    let paper_unplanned = &paper_verify.modes.as_ref().expect("a mode verdict").unplanned_contacts;
    assert!(
        paper_unplanned.iter().all(|u| u.duration_s <= 0.003),
        "{paper_unplanned:?}"
    );
    assert_flags_follow_unplanned_intervals(paper_files(), paper_unplanned);
    // three_links: its rollout touches the palm twice before the planned
    // arrival (5.4 and 6.0 ms, within the window). A contact is flagged
    // unplanned exactly in the frames of the verifier's unplanned intervals.
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("data/three_links.json")).unwrap();
    let plan = plan_scenario(&Scenario::from_json(&text).unwrap(), PlanRequest::Search, |_| {})
        .expect("three_links plans")
        .plan;
    let settings = VerifySettings::default();
    let verify = verify_plan(&plan, &settings);
    let traj = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, &settings);
    let files = render(&plan, Some(&verify), &[("lemke", &traj)], &RenderOptions::default()).expect("renders");
    let unplanned = &verify.modes.as_ref().expect("a mode verdict").unplanned_contacts;
    assert!(!unplanned.is_empty(), "three_links realises an unplanned contact");
    let flagged_frames = lemke_frames(&files)
        .iter()
        .filter(|f| contacts(f).iter().any(|c| c[6] == 1))
        .count();
    assert!(flagged_frames > 0, "no frame flags three_links' palm touches");
    assert_flags_follow_unplanned_intervals(&files, unplanned);
}
