//! Instance selection on a synthetic scene: synonyms, ordinals, relations, errors.

mod common;

use common::{living_room, viewer};
use llm_bridge::{AmbiguityPolicy, InstanceResolver, Reference, ResolveError, Resolver, RuleParser, Step};

/// Parse a one-step command and resolve its (first) target.
fn pick_with(resolver: &Resolver, command: &str) -> Result<u32, ResolveError> {
    let program = RuleParser::default().parse(command).unwrap_or_else(|e| panic!("{command}: {e}"));
    let target: &Reference = program[0].references()[0];
    resolver.resolve(target, &living_room(), &viewer()).map(|r| r.id)
}

fn pick(command: &str) -> Result<u32, ResolveError> {
    pick_with(&Resolver::default(), command)
}

#[test]
fn plain_descriptions_and_synonyms() {
    assert_eq!(pick("go to the sofa"), Ok(10));
    assert_eq!(pick("go to the couch"), Ok(10));
    assert_eq!(pick("face the television"), Ok(11));
    assert_eq!(pick("go to the TV"), Ok(11));
    assert_eq!(pick("go to the fridge"), Ok(12));
    assert_eq!(pick("go to the refrigerator"), Ok(12));
}

#[test]
fn egocentric_ordinals() {
    assert_eq!(pick("go to the second chair from the left"), Ok(2));
    assert_eq!(pick("go to the leftmost chair"), Ok(1));
    assert_eq!(pick("go to the rightmost chair"), Ok(4));
    assert_eq!(pick("go to the third chair from the right"), Ok(2));
    assert_eq!(pick("go to the chair on the far right"), Ok(4));
    assert_eq!(pick("go to the rightmost table"), Ok(21));
    assert_eq!(pick("go to the nearest box"), Ok(51));
    let e = pick("go to the fifth chair from the left").unwrap_err();
    assert!(e.to_string().starts_with("there are only 4 chairs (asked for number 5); which one?"), "{e}");
}

#[test]
fn relations() {
    assert_eq!(pick("go to the chair closest to the door"), Ok(4));
    assert_eq!(pick("go to the chair farthest from the door"), Ok(1));
    assert_eq!(pick("go to the chair next to the fridge"), Ok(1));
    assert_eq!(pick("go to the chair between the sofa and the fridge"), Ok(2));
    assert_eq!(pick("go to the lamp on the table"), Ok(30));
    assert_eq!(pick("go to the table with a lamp on top"), Ok(20));
    assert_eq!(pick("go to the table that is supporting the lamp"), Ok(20));
    assert_eq!(pick("go to the box under the table"), Ok(50));
    assert_eq!(pick("go to the table above the box"), Ok(21));
    // The sofa has a front (towards the viewer): left/right as seen facing it.
    assert_eq!(pick("go to the chair to the left of the sofa"), Ok(1));
    assert_eq!(pick("go to the chair on the right of the sofa"), Ok(4));
    assert_eq!(pick("go to the chair in front of the sofa"), Ok(2));
    // Both tables are equally squarely behind the sofa: ambiguous.
    let e = pick("go to the table behind the sofa").unwrap_err();
    assert!(matches!(&e, ResolveError::Ambiguous { candidates, .. } if candidates.len() == 2), "{e}");
}

#[test]
fn absent_ambiguous_unsatisfied() {
    let e = pick("go to the unicorn").unwrap_err();
    assert_eq!(e.to_string(), "no instance matches 'unicorn'");
    let e = pick("go to the chair").unwrap_err();
    assert_eq!(
        e.to_string(),
        "which chair? candidates: #1 chair at (3.00, 2.00), #2 chair at (3.00, 0.30), \
         #3 chair at (3.00, -1.00), #4 chair at (3.00, -2.50)"
    );
    // Both tables are equally close to the sofa: ask rather than guess.
    let e = pick("go to the table closest to the sofa").unwrap_err();
    assert!(matches!(&e, ResolveError::Ambiguous { candidates, .. } if candidates.len() == 2), "{e}");
    let e = pick("go to the chair on the sofa").unwrap_err();
    assert_eq!(e.to_string(), "no chair is on the sofa");
    let e = pick("go to the chair next to the unicorn").unwrap_err();
    assert_eq!(e.to_string(), "no instance matches 'unicorn'");
    // The evaluation policy always answers.
    let guess = Resolver::with_policy(AmbiguityPolicy::BestGuess);
    assert!(pick_with(&guess, "go to the chair").is_ok());
    assert!(pick_with(&guess, "go to the table closest to the sofa").is_ok());
    assert!(pick_with(&guess, "go to the unicorn").is_err());
}

#[test]
fn go_between_resolves_both() {
    let program = RuleParser::default().parse("go between the sofa and the tv").expect("parse");
    let Step::GoBetween { a, b } = &program[0] else { panic!("go_between expected") };
    let r = Resolver::default();
    assert_eq!(r.resolve(a, &living_room(), &viewer()).map(|x| x.id), Ok(10));
    assert_eq!(r.resolve(b, &living_room(), &viewer()).map(|x| x.id), Ok(11));
}
