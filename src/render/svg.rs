//! Small helpers for writing SVG and DOT text by hand.

/// Escape text for XML character data and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// A coordinate with two decimals, without a trailing `.00`.
pub fn n(x: f64) -> String {
    let s = format!("{x:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// A time label with the plan's millisecond resolution.
pub fn time(t: f64) -> String {
    format!("{t:.3} s")
}

/// The XML declaration and the opening `<svg>` tag of a `w × h` picture;
/// `extra` is inserted among its attributes (may be empty).
pub fn open(w: f64, h: f64, class: &str, extra: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"{class}\"{extra} \
         width=\"{}\" height=\"{}\" viewBox=\"0 0 {} {}\" font-family=\"DejaVu Sans, sans-serif\">\n",
        n(w),
        n(h),
        n(w),
        n(h)
    )
}

/// The SVG text without its XML declaration, for inlining into HTML.
pub fn inline(svg: &str) -> &str {
    match svg.strip_prefix("<?xml") {
        Some(rest) => rest.find("?>").map_or(svg, |i| rest[i + 2..].trim_start()),
        None => svg,
    }
}

/// An arrow from `a` to `b` (screen coordinates) with a filled head of
/// length `head` px.
pub fn arrow(a: [f64; 2], b: [f64; 2], head: f64, class: &str, color: &str, width: f64) -> String {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len = d[0].hypot(d[1]);
    if len < 1e-9 {
        return String::new();
    }
    let u = [d[0] / len, d[1] / len];
    let h = head.min(0.6 * len);
    let base = [b[0] - h * u[0], b[1] - h * u[1]];
    let w = 0.45 * h;
    let l = [base[0] - w * u[1], base[1] + w * u[0]];
    let r = [base[0] + w * u[1], base[1] - w * u[0]];
    format!(
        "<g class=\"{class}\"><line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{color}\" stroke-width=\"{}\"/>\
         <polygon points=\"{},{} {},{} {},{}\" fill=\"{color}\"/></g>\n",
        n(a[0]),
        n(a[1]),
        n(base[0]),
        n(base[1]),
        n(width),
        n(b[0]),
        n(b[1]),
        n(l[0]),
        n(l[1]),
        n(r[0]),
        n(r[1])
    )
}
