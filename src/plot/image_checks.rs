//! Test helpers that judge rendered figures: PNG pixel statistics and SVG well-formedness.

use std::collections::{BTreeMap, HashSet};

/// A decoded RGB8 image.
pub(crate) struct Image {
    pub w: usize,
    pub h: usize,
    pub rgb: Vec<u8>,
}

impl Image {
    pub(crate) fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.w + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

pub(crate) fn decode_png(bytes: &[u8]) -> Image {
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "not a PNG signature"
    );
    let decoder = png::Decoder::new(bytes);
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("PNG frame");
    assert_eq!(info.color_type, png::ColorType::Rgb, "expected RGB8");
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "expected RGB8");
    buf.truncate(info.buffer_size());
    Image {
        w: info.width as usize,
        h: info.height as usize,
        rgb: buf,
    }
}

/// Pixel statistics over a rectangle (fractions of width and height).
pub(crate) struct Stats {
    /// Fraction of pixels that are not white.
    pub ink: f64,
    /// Colours (quantised to 32 levels per channel) covering at least 0.05 % of the region,
    /// greys excluded: the series and bands, not the text, frame and grid.
    pub chromatic_colours: usize,
}

pub(crate) fn stats(img: &Image, x0: f64, y0: f64, x1: f64, y1: f64) -> Stats {
    let (xa, xb) = ((x0 * img.w as f64) as usize, (x1 * img.w as f64) as usize);
    let (ya, yb) = ((y0 * img.h as f64) as usize, (y1 * img.h as f64) as usize);
    let mut ink = 0usize;
    let mut counts: BTreeMap<[u8; 3], usize> = BTreeMap::new();
    for y in ya..yb {
        for x in xa..xb {
            let p = img.pixel(x, y);
            if p != [255, 255, 255] {
                ink += 1;
            }
            let spread = p.iter().max().unwrap_or(&0) - p.iter().min().unwrap_or(&0);
            if spread > 12 {
                *counts.entry([p[0] / 8, p[1] / 8, p[2] / 8]).or_insert(0) += 1;
            }
        }
    }
    let total = ((xb - xa) * (yb - ya)).max(1);
    let min_count = (total / 2000).max(1);
    Stats {
        ink: ink as f64 / total as f64,
        chromatic_colours: counts.values().filter(|&&c| c >= min_count).count(),
    }
}

/// Asserts the PNG shows a real plot in its panel region (below the title and legend).
pub(crate) fn assert_png_has_plot(bytes: &[u8], min_colours: usize, what: &str) -> Image {
    let img = decode_png(bytes);
    assert!(
        img.w >= 600 && img.h >= 300,
        "{what}: {} x {} px is too small",
        img.w,
        img.h
    );
    let s = stats(&img, 0.03, 0.25, 0.97, 0.97);
    assert!(
        s.ink > 0.03 && s.ink < 0.9,
        "{what}: {:.1} % of the plot region is ink; expected a drawn plot, not blank or solid",
        100.0 * s.ink
    );
    assert!(
        s.chromatic_colours >= min_colours,
        "{what}: {} distinct colours in the plot region; expected at least {min_colours}",
        s.chromatic_colours
    );
    img
}

/// Number of pixels close (each channel within `tol`) to `colour`.
pub(crate) fn count_colour(img: &Image, colour: [u8; 3], tol: u8) -> usize {
    img.rgb
        .chunks_exact(3)
        .filter(|p| (0..3).all(|i| p[i].abs_diff(colour[i]) <= tol))
        .count()
}

/// A small XML well-formedness check: balanced, properly nested tags, quoted unique attributes,
/// known entities, nothing after the root element. Returns the element names in document order.
pub(crate) fn check_xml(doc: &str) -> Result<Vec<String>, String> {
    let b = doc.as_bytes();
    let mut i = 0;
    let mut stack: Vec<String> = Vec::new();
    let mut names = Vec::new();
    let mut root_closed = false;
    while i < b.len() {
        if b[i] == b'<' {
            if doc[i..].starts_with("<?") {
                i += doc[i..].find("?>").ok_or("unterminated <?")? + 2;
                continue;
            }
            if doc[i..].starts_with("<!--") {
                i += doc[i..].find("-->").ok_or("unterminated comment")? + 3;
                continue;
            }
            if doc[i..].starts_with("<!") {
                i += doc[i..].find('>').ok_or("unterminated <!")? + 1;
                continue;
            }
            let end = i + doc[i..].find('>').ok_or("unterminated tag")?;
            let inner = &doc[i + 1..end];
            if let Some(name) = inner.strip_prefix('/') {
                let name = name.trim();
                match stack.pop() {
                    Some(open) if open == name => {}
                    other => return Err(format!("</{name}> closes {other:?} at byte {i}")),
                }
                root_closed = stack.is_empty();
            } else {
                if root_closed {
                    return Err(format!("element after the root at byte {i}"));
                }
                let self_closing = inner.ends_with('/');
                let body = inner.trim_end_matches('/');
                let name = check_tag(body).map_err(|e| format!("{e} at byte {i}"))?;
                names.push(name.clone());
                if self_closing {
                    root_closed = stack.is_empty();
                } else {
                    stack.push(name);
                }
            }
            i = end + 1;
        } else {
            let next = doc[i..].find('<').map_or(b.len(), |k| i + k);
            check_text(&doc[i..next]).map_err(|e| format!("{e} at byte {i}"))?;
            if stack.is_empty() && !doc[i..next].trim().is_empty() {
                return Err(format!("text outside the root at byte {i}"));
            }
            i = next;
        }
    }
    if let Some(open) = stack.pop() {
        return Err(format!("<{open}> never closed"));
    }
    if names.is_empty() {
        return Err("no element".into());
    }
    Ok(names)
}

fn check_tag(body: &str) -> Result<String, String> {
    let name_end = body.find(|c: char| c.is_whitespace()).unwrap_or(body.len());
    let name = &body[..name_end];
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_alphanumeric() || ":_-.".contains(c))
    {
        return Err(format!("bad element name '{name}'"));
    }
    let mut rest = body[name_end..].trim_start();
    let mut seen = HashSet::new();
    while !rest.is_empty() {
        let eq = rest
            .find('=')
            .ok_or(format!("attribute without value in <{name}>"))?;
        let attr = rest[..eq].trim();
        if attr.is_empty() || attr.contains(char::is_whitespace) || !seen.insert(attr.to_string()) {
            return Err(format!("bad or repeated attribute '{attr}' in <{name}>"));
        }
        let after = rest[eq + 1..].trim_start();
        let quote = after.chars().next().ok_or("missing attribute value")?;
        if quote != '"' && quote != '\'' {
            return Err(format!("unquoted attribute '{attr}' in <{name}>"));
        }
        let close = after[1..]
            .find(quote)
            .ok_or("unterminated attribute value")?;
        let value = &after[1..1 + close];
        if value.contains('<') {
            return Err(format!("'<' in attribute '{attr}'"));
        }
        check_text(value)?;
        rest = after[close + 2..].trim_start();
    }
    Ok(name.to_string())
}

fn check_text(text: &str) -> Result<(), String> {
    let mut rest = text;
    while let Some(k) = rest.find('&') {
        let semi = rest[k..].find(';').ok_or("'&' without ';'")?;
        let entity = &rest[k + 1..k + semi];
        let ok = matches!(entity, "lt" | "gt" | "amp" | "quot" | "apos")
            || entity
                .strip_prefix("#x")
                .is_some_and(|h| u32::from_str_radix(h, 16).is_ok())
            || entity
                .strip_prefix('#')
                .is_some_and(|d| d.parse::<u32>().is_ok());
        if !ok {
            return Err(format!("unknown entity &{entity};"));
        }
        rest = &rest[k + semi + 1..];
    }
    Ok(())
}

#[test]
fn xml_checker_rejects_what_it_should() {
    assert!(check_xml("<svg a=\"1\"><g><text>x &amp; y</text></g></svg>").is_ok());
    assert!(check_xml("<svg><g></svg>").is_err());
    assert!(check_xml("<svg a=1></svg>").is_err());
    assert!(check_xml("<svg a=\"1\" a=\"2\"></svg>").is_err());
    assert!(check_xml("<svg>a & b</svg>").is_err());
    assert!(check_xml("<svg></svg><svg></svg>").is_err());
    assert!(check_xml("<svg><g/></svg>").is_ok());
}
