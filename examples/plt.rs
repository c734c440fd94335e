use plotters::prelude::*;
fn main() {
    let root = SVGBackend::new("/tmp/t.svg", (640, 400)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let mut chart = ChartBuilder::on(&root).caption("Test caption", ("sans-serif", 20)).margin(10).x_label_area_size(40).y_label_area_size(50).build_cartesian_2d(0f64..10f64, -1f64..1f64).unwrap();
    chart.configure_mesh().x_desc("t [s]").y_desc("r1 [V]").draw().unwrap();
    chart.draw_series(LineSeries::new((0..100).map(|i| (i as f64/10.0, (i as f64/10.0).sin())), &RED)).unwrap().label("sin").legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().unwrap();
    root.present().unwrap();
}
