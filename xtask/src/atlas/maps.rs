//! The atlas's pictures as SVG files (`OUT/maps/*.svg`), drawn with plotters,
//! for documents and slides (atlas.html has the same maps, clickable):
//!
//! - `BACKEND-NPxNC-success-I-J.svg`: the success-rate heat map over axes I
//!   (x) and J (y) of the spec (0-based, each pair of the first four axes),
//!   NDO on, NDO off and their difference (on − off, in points) side by side;
//!   one cell per pair of (binned) axis values, pooling the other axes;
//! - `BACKEND-NPxNC-push-boundary.svg` (an atlas with a push-force and a
//!   push-onset axis): the largest force with every run of at most that force
//!   walking, against the onset, with and without the observer.
//!
//! Colours as in atlas.html: red (0 %) – yellow – green (100 %); the
//! difference blue where the observer helps, red where it hurts.

use super::html::{self, Bins};
use super::spec::Resolved;
use super::table::Row;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const FONT: &str = "sans-serif";
/// Cell size [px] and the margins of a heat-map panel.
const CELL: (i32, i32) = (46, 30);
const LEFT: i32 = 64;
const TOP: i32 = 40;
const BOTTOM: i32 = 56;
const RIGHT: i32 = 16;

/// A drawing failure (the plotters error's message).
#[derive(Debug)]
pub struct MapError(pub String);

impl<E: std::error::Error> From<E> for MapError {
    fn from(e: E) -> Self {
        Self(e.to_string())
    }
}

type Res<T> = Result<T, MapError>;
type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// One heat map: its title, whether it shows a difference, and the value of
/// each filled cell (`(ix, iy)`; a rate in [0, 1] or a difference in [-1, 1]).
struct Panel {
    title: String,
    diff: bool,
    cells: BTreeMap<(usize, usize), f64>,
}

/// The panels of axes `i` × `j`: NDO on, NDO off (those the rows have) and,
/// when both are there, on − off.
fn pair_panels(rows: &[&Row], bx: &Bins, by: &Bins, i: usize, j: usize) -> Vec<Panel> {
    let mut grid: BTreeMap<(usize, usize, bool), Vec<&Row>> = BTreeMap::new();
    for r in rows {
        if let (Some(a), Some(b)) = (bx.index(r.values[i]), by.index(r.values[j])) {
            grid.entry((a, b, r.ndo)).or_default().push(r);
        }
    }
    let present = |ndo: bool| rows.iter().any(|r| r.ndo == ndo);
    let rate = |ndo: bool| -> BTreeMap<(usize, usize), f64> {
        grid.iter()
            .filter(|(k, _)| k.2 == ndo)
            .filter_map(|(k, v)| Some(((k.0, k.1), html::rate_of(v)?)))
            .collect()
    };
    let mut out: Vec<Panel> = [true, false]
        .into_iter()
        .filter(|&n| present(n))
        .map(|ndo| Panel {
            title: format!("success rate, NDO {}", if ndo { "on" } else { "off" }),
            diff: false,
            cells: rate(ndo),
        })
        .collect();
    if out.len() == 2 {
        let cells = out[0]
            .cells
            .iter()
            .filter_map(|(k, on)| Some((*k, on - out[1].cells.get(k)?)))
            .collect();
        out.push(Panel {
            title: "on − off [points]".into(),
            diff: true,
            cells,
        });
    }
    out
}

/// Narrowest panel [px]: room for its title and axis names over few columns
/// (a two-literal categorical axis).
const MIN_WIDTH: i32 = 280;

fn panel_size(bx: &Bins, by: &Bins) -> (u32, u32) {
    let w = (LEFT + CELL.0 * bx.centres.len() as i32 + RIGHT).max(MIN_WIDTH);
    let h = TOP + CELL.1 * by.centres.len() as i32 + BOTTOM;
    (w as u32, h as u32)
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// One heat map in pixel coordinates: a rectangle per filled cell, its value
/// in it, the axis labels under and left of the grid.
fn draw_panel(area: &Area, p: &Panel, bx: &Bins, by: &Bins, names: (&str, &str)) -> Res<()> {
    let (nx, ny) = (bx.centres.len() as i32, by.centres.len() as i32);
    let centred = Pos::new(HPos::Center, VPos::Center);
    let title = (FONT, 15).into_font().style(FontStyle::Bold);
    area.draw(&Text::new(p.title.clone(), (LEFT, 14), title))?;
    for (&(ix, iy), &v) in &p.cells {
        // y grows upward
        let (x, y) = (
            LEFT + CELL.0 * ix as i32,
            TOP + CELL.1 * (ny - 1 - iy as i32),
        );
        let fill = if p.diff {
            html::diff_rgb(v)
        } else {
            html::rate_rgb(v)
        };
        area.draw(&Rectangle::new(
            [(x, y), (x + CELL.0, y + CELL.1)],
            rgb(fill).filled(),
        ))?;
        let label = if p.diff {
            format!("{:+.0}", 100.0 * v)
        } else {
            format!("{:.0}", 100.0 * v)
        };
        let style = (FONT, 11).into_font().color(&BLACK).pos(centred);
        area.draw(&Text::new(label, (x + CELL.0 / 2, y + CELL.1 / 2), style))?;
    }
    let lab = (FONT, 11).into_font().color(&BLACK);
    let yb = TOP + CELL.1 * ny;
    for ix in 0..nx {
        let at = (LEFT + CELL.0 * ix + CELL.0 / 2, yb + 10);
        let s = lab.clone().pos(Pos::new(HPos::Center, VPos::Center));
        area.draw(&Text::new(bx.label(ix as usize), at, s))?;
    }
    for iy in 0..ny {
        let at = (LEFT - 5, TOP + CELL.1 * (ny - 1 - iy) + CELL.1 / 2);
        let s = lab.clone().pos(Pos::new(HPos::Right, VPos::Center));
        area.draw(&Text::new(by.label(iy as usize), at, s))?;
    }
    let desc = (FONT, 12).into_font().color(&RGBColor(85, 85, 85));
    area.draw(&Text::new(
        format!("x: {}", names.0),
        (LEFT, yb + 26),
        desc.clone(),
    ))?;
    area.draw(&Text::new(format!("y: {}", names.1), (LEFT, yb + 42), desc))?;
    Ok(())
}

/// The heat maps of axes `i` (x) × `j` (y), side by side, as one SVG.
fn pair_svg(
    rows: &[&Row],
    (i, j): (usize, usize),
    (bx, by): (&Bins, &Bins),
    names: (&str, &str),
) -> Res<String> {
    let panels = pair_panels(rows, bx, by, i, j);
    let (pw, ph) = panel_size(bx, by);
    let mut svg = String::new();
    {
        let size = (pw * panels.len().max(1) as u32, ph);
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (p, a) in panels.iter().zip(&areas) {
            draw_panel(a, p, bx, by, names)?;
        }
        root.present()?;
    }
    Ok(svg)
}

/// The survivable-push boundary against the onset, as one SVG.
fn boundary_svg(rows: &[&Row], f: usize, o: usize, names: (&str, &str)) -> Res<String> {
    let series = html::boundary_series(rows, f, o);
    let pts = || series.iter().flat_map(|s| s.2.iter());
    let (x0, x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.0), a.1.max(p.0))
    });
    let (y0, y1) = pts().fold((0.0f64, 0.0f64), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    let (x0, x1) = if x0.is_finite() && x1 > x0 {
        (x0, x1)
    } else {
        (0.0, 1.0)
    };
    let pad = 0.05 * (y1 - y0).max(1.0);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .margin(10)
            .margin_right(20)
            .caption(
                "survivable push: largest force with every weaker run walking",
                (FONT, 15),
            )
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
        chart
            .configure_mesh()
            .x_desc(names.0)
            .y_desc(format!("{} [N]", names.1))
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 13))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()?;
        for (name, colour, p) in &series {
            let c = hex(colour);
            let line: Vec<(f64, f64)> = p.iter().map(|q| (q.0, q.1)).collect();
            chart
                .draw_series(LineSeries::new(line.clone(), c.stroke_width(2)))?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2)));
            chart.draw_series(line.into_iter().map(|q| Circle::new(q, 4, c.filled())))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(RGBColor(180, 180, 180))
            .label_font((FONT, 12))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        root.present()?;
    }
    Ok(svg)
}

/// `#rrggbb` to a colour.
fn hex(s: &str) -> RGBColor {
    let v = |i: usize| u8::from_str_radix(s.get(i..i + 2).unwrap_or("00"), 16).unwrap_or(0);
    RGBColor(v(1), v(3), v(5))
}

/// Write every picture into `dir/maps/` (created); returns the files written.
pub fn write_all(dir: &Path, res: &Resolved, rows: &[Row]) -> std::io::Result<Vec<PathBuf>> {
    let maps = dir.join("maps");
    std::fs::create_dir_all(&maps)?;
    let io = |e: MapError| std::io::Error::other(format!("drawing the atlas maps: {}", e.0));
    let names = res.axis_names();
    let d = names.len();
    let mut written = Vec::new();
    for ((b, np, nc), rs) in html::configs(rows) {
        let tag = format!("{b}-{np}x{nc}");
        for i in 0..d {
            for j in i + 1..d.min(4) {
                let (bx, by) = (Bins::of_axis(res, &rs, i), Bins::of_axis(res, &rs, j));
                let svg = pair_svg(&rs, (i, j), (&bx, &by), (&names[i], &names[j])).map_err(io)?;
                let p = maps.join(format!("{tag}-success-{i}-{j}.svg"));
                std::fs::write(&p, svg)?;
                written.push(p);
            }
        }
        if let Some((f, o)) = html::push_axes(res) {
            let onset = html::onset_label(res, o);
            let svg = boundary_svg(&rs, f, o, (&onset, &names[f])).map_err(io)?;
            let p = maps.join(format!("{tag}-push-boundary.svg"));
            std::fs::write(&p, svg)?;
            written.push(p);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 × 3 grid, NDO on and off, two runs per cell and setting; a run
    /// succeeds when `ok(ix, iy, ndo, k)`.
    fn grid_rows(ok: impl Fn(usize, usize, bool, usize) -> bool) -> Vec<Row> {
        let mut rows = Vec::new();
        for ix in 0..4 {
            for iy in 0..3 {
                for ndo in [true, false] {
                    for k in 0..2 {
                        rows.push(Row {
                            index: rows.len(),
                            point: ix * 3 + iy,
                            values: vec![10.0 * ix as f64, 0.1 * iy as f64],
                            backend: "riccati-rti".into(),
                            ndo,
                            np: 20,
                            nc: 10,
                            status: if ok(ix, iy, ndo, k) {
                                "completed"
                            } else {
                                "fell"
                            }
                            .into(),
                            fall_cause: String::new(),
                            steps: 1,
                            rms_deg: 0.1,
                            max_deg: 0.2,
                            peak_torque_nm: 1.0,
                            contact_violations: 0,
                            tick_p50_ms: 0.1,
                            tick_max_ms: 0.2,
                            wall_s: 0.0,
                            note: String::new(),
                        });
                    }
                }
            }
        }
        rows
    }

    fn bins(rows: &[&Row], k: usize) -> Bins {
        Bins::new(rows.iter().map(|r| r.values[k]))
    }

    fn fills(svg: &str) -> Vec<String> {
        svg.match_indices("<rect")
            .map(|(i, _)| {
                let tag = &svg[i..i + svg[i..].find("/>").unwrap()];
                let f = tag.find("fill=\"").map_or("", |k| &tag[k + 6..]);
                f[..f.find('"').unwrap_or(0)].to_string()
            })
            .collect()
    }

    fn css(c: [u8; 3]) -> String {
        format!("#{:02X}{:02X}{:02X}", c[0], c[1], c[2])
    }

    #[test]
    fn a_pair_map_has_one_cell_per_grid_point_and_panel_with_the_rates_colour() {
        // on: walks where ix <= iy + 1; off: only ix = 0; one of the two runs
        // of cell (3, 0) with the observer walks (rate 0.5)
        let ok = |ix: usize, iy: usize, ndo: bool, k: usize| {
            if ndo {
                ix <= iy + 1 || (ix == 3 && iy == 0 && k == 0)
            } else {
                ix == 0
            }
        };
        let rows = grid_rows(ok);
        let refs: Vec<&Row> = rows.iter().collect();
        let (bx, by) = (bins(&refs, 0), bins(&refs, 1));
        let svg = pair_svg(&refs, (0, 1), (&bx, &by), ("force", "onset")).unwrap();
        let f = fills(&svg);
        // the white background, then 12 cells in each of 3 panels
        assert_eq!(f.len(), 1 + 3 * 12, "{f:?}");
        let count = |c: String| f.iter().filter(|x| x.eq_ignore_ascii_case(&c)).count();
        let green = css(html::rate_rgb(1.0));
        // on: ix <= iy + 1 -> 2 + 3 + 4 = 9 cells; off: ix = 0 -> 3 cells
        assert_eq!(count(green), 9 + 3);
        assert_eq!(count(css(html::rate_rgb(0.5))), 1);
        // difference +100 where on walks and off does not: 9 - 3 cells
        assert_eq!(count(css(html::diff_rgb(1.0))), 6);
        assert_eq!(count(css(html::diff_rgb(0.5))), 1);
        assert_eq!(svg.matches("+100").count(), 6);
    }

    #[test]
    fn a_map_of_one_observer_setting_has_one_panel() {
        let rows: Vec<Row> = grid_rows(|ix, _, _, _| ix < 2)
            .into_iter()
            .filter(|r| r.ndo)
            .collect();
        let refs: Vec<&Row> = rows.iter().collect();
        let (bx, by) = (bins(&refs, 1), bins(&refs, 0));
        let f = fills(&pair_svg(&refs, (1, 0), (&bx, &by), ("onset", "force")).unwrap());
        assert_eq!(f.len(), 1 + 12);
    }
}
