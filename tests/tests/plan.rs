//! The graph planner's declared node I/O and the parameter scope's checks.

use lasvk_graph::nn::{declare, Init};
use lasvk_graph::plan::Planner;
use lasvk_graph::Error;
use lasvk_tests::Gpu;

/// A node sees only the tensors it declared: a slot taken from another node's declaration
/// (the only way to name a tensor it did not declare) fails the build, naming the node.
#[test]
fn a_node_cannot_read_what_it_did_not_declare() {
    let gpu = Gpu::new();
    let input = gpu.ctx().tensor(&[64], lasvk_engine::DType::F32, "io test input").unwrap();
    let build = |cheat: bool| {
        let mut p = Planner::new(gpu.ctx(), "io test");
        let x = p.external(&input);
        let (a, b, c) = (p.value(&[64]), p.value(&[64]), p.value(&[64]));
        let mut n = p.node("copy x to a");
        let (rx, wa) = (n.read(x), n.write(a));
        n.record(move |rec, io| rec.copy(&io.get(rx)?.view, &io.get(wa)?.view));
        let mut n = p.node("copy a to b");
        let (ra, wb) = (n.read(a), n.write(b));
        n.record(move |rec, io| rec.copy(&io.get(ra)?.view, &io.get(wb)?.view));
        let mut n = p.node("copy b to c");
        let wc = n.write(c);
        // Honest: declares b; cheating: reuses the previous node's slot of b.
        let rb = if cheat { wb } else { n.read(b) };
        n.record(move |rec, io| rec.copy(&io.get(rb)?.view, &io.get(wc)?.view));
        p.finish()
    };
    let planned = build(false).unwrap();
    drop(planned);
    match build(true) {
        Err(Error::UndeclaredAccess { node }) => assert_eq!(node, "copy b to c"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("an undeclared read was recorded"),
    }
    let e = build(true).err().unwrap().to_string();
    assert!(e.contains("`copy b to c`") && e.contains("did not declare"), "{e}");
    drop(input);
    gpu.finish();
}

/// The parameter list a walk declares checks a tensor set by name and shape, and refuses a
/// name declared twice.
#[test]
fn declared_parameters_check_missing_unknown_and_shapes() {
    let (_, list) = declare("toy", |s| {
        let conv = s.push("ups").push(3).push("conv");
        Ok((conv.param("weight", [4, 2, 3, 3, 3], Init::FanIn(54)), conv.param("bias", [4], Init::Small)))
    })
    .unwrap();
    assert_eq!(
        list.shapes(),
        vec![("ups.3.conv.weight".into(), vec![4, 2, 3, 3, 3]), ("ups.3.conv.bias".into(), vec![4])]
    );
    let (w, b, x): (&[usize], &[usize], &[usize]) = (&[4, 2, 3, 3, 3], &[4], &[1]);
    list.check([("ups.3.conv.weight", w), ("ups.3.conv.bias", b)], str::to_string).unwrap();
    let e = list.check([("ups.3.conv.weight", w)], str::to_string).unwrap_err();
    assert!(matches!(&e, Error::MissingParameter { name, .. } if name == "ups.3.conv.bias"), "{e}");
    let e = list.check([("ups.3.conv.weight", w), ("ups.3.conv.bias", x)], |n| format!("p.{n}")).unwrap_err();
    assert_eq!(e.to_string(), "toy: `p.ups.3.conv.bias` has shape [1], expected [4]");
    let e = list.check([("ups.3.conv.weight", w), ("ups.3.conv.bias", b), ("extra", x)], str::to_string).unwrap_err();
    assert!(matches!(&e, Error::UnknownParameter { name, .. } if name == "extra"), "{e}");
    let twice = declare("toy", |s| Ok((s.param("w", [1], Init::One), s.param("w", [1], Init::One))));
    assert!(twice.err().unwrap().to_string().contains("`w` declared twice"));
    let random = list.random(1);
    assert_eq!(random["ups.3.conv.weight"].0.len(), 216);
}
