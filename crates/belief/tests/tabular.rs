//! The generic tabular filter and the `.pomdp` reader: Tiger written out by hand (known
//! posteriors after listening), the same model in the other syntactic forms, and malformed
//! files whose errors name the line.

use belief::{
    MAX_POMDP_COUNT, MAX_POMDP_ENTRIES, MAX_POMDP_ROWS, ParseErrorKind, TabularError, TabularFilter,
    TabularPomdp, Values, parse_pomdp,
};

/// Tiger (Kaelbling, Littman and Cassandra, 1998), in the matrix forms.
const TIGER: &str = "\
# The tiger problem.
discount: 0.95
values: reward
states: tiger-left tiger-right
actions: listen open-left open-right
observations: tiger-left tiger-right

start: uniform

T: listen
identity

T: open-left
uniform

T: open-right
uniform

O: listen
0.85 0.15
0.15 0.85

O: open-left
uniform

O: open-right
uniform

R: listen : * : * : * -1
R: open-left : tiger-left : * : * -100
R: open-left : tiger-right : * : * 10
R: open-right : tiger-left : * : * 10
R: open-right : tiger-right : * : * -100
";

/// The same model in entry and row forms, with indices, counts, wildcards and glued colons.
const TIGER_ENTRIES: &str = "\
discount:0.95
values: reward
states: 2
actions: listen open-left open-right
observations: 2
start include: 0 1
T:listen:0:0 1.0
T: listen : 1 : 1 1.0
T: open-left : *
0.5 0.5
T: open-right : * : * 0.5
O: listen : 0 : 0 0.85
O: listen : 0 : 1 0.15
O: listen : 1
0.15 0.85
O: open-left : * uniform
O: 2 : * : * 0.5  # action by index
R: * : * : * : * -1
R: open-left : 0 : * : * -100
R: open-left : 1 : * : * 10
R: open-right : 0 : * : * 10
R: open-right : 1 : * : * -100
";

fn check_posterior(filter: &TabularFilter<&TabularPomdp>, left: f64) {
    assert!((filter.prob(0) - left).abs() < 1e-12, "P(tiger-left) = {}, expected {left}", filter.prob(0));
    assert!((filter.prob(0) + filter.prob(1) - 1.0).abs() < 1e-12);
}

#[test]
fn listening_to_the_tiger_gives_the_textbook_posteriors() {
    let file = parse_pomdp(TIGER).unwrap();
    assert_eq!(file.discount, 0.95);
    assert_eq!(file.values, Values::Reward);
    assert_eq!(file.states, ["tiger-left", "tiger-right"]);
    assert_eq!(file.actions, ["listen", "open-left", "open-right"]);
    let (listen, open_left, hear_left, hear_right) = (0, 1, 0, 1);
    let mut f = TabularFilter::new(&file.model);
    check_posterior(&f, 0.5);
    f.update(listen, hear_left).unwrap();
    check_posterior(&f, 0.85);
    f.update(listen, hear_left).unwrap();
    check_posterior(&f, 0.85 * 0.85 / (0.85 * 0.85 + 0.15 * 0.15));
    f.update(listen, hear_right).unwrap();
    check_posterior(&f, 0.85);
    // Opening a door resets the problem: the tiger is behind either door again.
    f.update(open_left, hear_right).unwrap();
    check_posterior(&f, 0.5);
    assert_eq!(f.steps(), 4);
    assert_eq!(file.reward(listen, 0, 1, 0), -1.0);
    assert_eq!(file.reward(open_left, 0, 0, 1), -100.0);
    assert_eq!(file.reward(open_left, 1, 0, 1), 10.0);
    assert_eq!(file.reward(2, 0, 1, 1), 10.0);
}

#[test]
fn every_syntactic_form_gives_the_same_model() {
    let a = parse_pomdp(TIGER).unwrap();
    let b = parse_pomdp(TIGER_ENTRIES).unwrap();
    assert_eq!(a.model, b.model);
    for act in 0..3 {
        for s in 0..2 {
            for e in 0..2 {
                for o in 0..2 {
                    assert_eq!(a.reward(act, s, e, o), b.reward(act, s, e, o), "R({act}, {s}, {e}, {o})");
                }
            }
        }
    }
}

#[test]
fn an_impossible_observation_is_a_typed_error_and_changes_nothing() {
    let text = TIGER.replace("0.85 0.15\n0.15 0.85", "1 0\n0 1");
    let file = parse_pomdp(&text).unwrap();
    let mut f = TabularFilter::new(&file.model);
    f.update(0, 0).unwrap();
    check_posterior(&f, 1.0);
    let err = f.update(0, 1).unwrap_err();
    assert_eq!(err, TabularError::ImpossibleObservation { step: 2, action: 0, observation: 1 });
    check_posterior(&f, 1.0);
    assert_eq!(f.support(), [0]);
    assert!(matches!(f.update(3, 0), Err(TabularError::OutOfRange { what: "action", .. })));
    assert!(matches!(f.update(0, 2), Err(TabularError::OutOfRange { what: "observation", .. })));
}

#[test]
fn the_start_forms_are_read() {
    let with_start = |start: &str| {
        let text = TIGER.replace("start: uniform", start);
        parse_pomdp(&text).map(|f| f.model.start().to_vec())
    };
    assert_eq!(with_start("start: 0.25 0.75").unwrap(), [0.25, 0.75]);
    assert_eq!(with_start("start: tiger-right").unwrap(), [0.0, 1.0]);
    assert_eq!(with_start("start: 1").unwrap(), [0.0, 1.0]);
    assert_eq!(with_start("start exclude: tiger-left").unwrap(), [0.0, 1.0]);
    assert_eq!(with_start("start include: tiger-left tiger-right").unwrap(), [0.5, 0.5]);
    assert_eq!(with_start("").unwrap(), [0.5, 0.5]);
}

/// `(file, expected line, predicate on the error kind)`.
fn check_error(text: &str, line: usize, kind: impl Fn(&ParseErrorKind) -> bool) {
    let err = parse_pomdp(text).unwrap_err();
    assert_eq!(err.line, line, "{err}");
    assert!(kind(&err.kind), "unexpected kind: {err}");
    assert!(err.to_string().starts_with(&format!("line {line}: ")));
}

#[test]
fn a_row_that_does_not_sum_to_one_is_named_by_line_table_action_and_state() {
    let text = TIGER.replace("R: listen", "T: listen : tiger-left : tiger-right 0.5\nR: listen");
    let err = parse_pomdp(&text).unwrap_err().to_string();
    assert_eq!(err, "line 29: T row of action `listen`, state `tiger-left` sums to 1.5, not 1");
}

#[test]
fn malformed_files_are_errors_that_name_the_line() {
    check_error(
        &TIGER.replace("T: open-left\n", "T: open-middle\n"),
        13,
        |k| matches!(k, ParseErrorKind::UnknownName { what: "action", name } if name == "open-middle"),
    );
    check_error(&TIGER.replace("0.85 0.15\n0.15 0.85", "0.85 0.15\n0.15"), 21, |k| {
        matches!(k, ParseErrorKind::WrongCount { expected: 4, found: 3, .. })
    });
    check_error(
        &TIGER.replace("0.85 0.15\n", "1.85 0.15\n"),
        20,
        |k| matches!(k, ParseErrorKind::NotAProbability { value } if *value == 1.85),
    );
    // A row that does not sum to 1 is reported at the entry that last wrote it.
    check_error(
        &TIGER.replace("R: listen", "T: listen : tiger-left : tiger-right 0.5\nR: listen"),
        29,
        |k| matches!(k, ParseErrorKind::RowSum { .. }),
    );
    check_error(&TIGER.replace("discount: 0.95\n", ""), 32, |k| {
        matches!(k, ParseErrorKind::Missing { what: "discount" })
    });
    check_error(&TIGER.replace("values: reward", "values: money"), 3, |k| {
        matches!(k, ParseErrorKind::Expected { .. })
    });
    check_error(
        &TIGER.replace("O: open-right", "Q: open-right"),
        26,
        |k| matches!(k, ParseErrorKind::Expected { found, .. } if found == "Q"),
    );
    check_error(&TIGER.replace("R: listen : * : * : * -1", "R: listen : * : 5 : * -1"), 29, |k| {
        matches!(k, ParseErrorKind::IndexOutOfRange { what: "state", index: 5, count: 2 })
    });
    check_error("discount: 0.9\nT: a identity\nstates: 2\n", 2, |k| {
        matches!(k, ParseErrorKind::Undeclared { .. })
    });
    check_error(&TIGER.replace("actions: listen", "actions: listen\nstates: 2\nactions: listen"), 6, |k| {
        matches!(k, ParseErrorKind::Redeclared { what: "states" })
    });
    check_error("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0 :", 5, |k| {
        matches!(k, ParseErrorKind::UnexpectedEnd { .. })
    });
}

fn too_large(what: &'static str, max: usize) -> impl Fn(&ParseErrorKind) -> bool {
    move |k| matches!(k, ParseErrorKind::TooLarge { what: w, max: m, .. } if *w == what && *m == max)
}

/// Found by the `pomdp` fuzz target: `actions: 7777777777777777772` (a count beyond memory)
/// panicked with "capacity overflow" while the names were made. Sizes past the reader's bounds are a typed
/// error, before anything is allocated, and so is a short file whose wildcards or `uniform`
/// would write more entries than it may.
#[test]
fn sizes_beyond_the_bounds_are_refused_before_anything_is_allocated() {
    let head = "discount: 0.9\nvalues: reward\n";
    check_error(&format!("{head}states: 7777777777777777777\n"), 3, too_large("states", MAX_POMDP_COUNT));
    check_error(
        &format!("{head}states: 4096\nactions: 1025\n"),
        4,
        too_large("the rows of a table (actions × states)", MAX_POMDP_ROWS),
    );
    let dense = format!("{head}states: 5000\nactions: 1\nobservations: 1\nT: * uniform\n");
    check_error(&dense, 6, too_large("the table entries written", MAX_POMDP_ENTRIES));
    let wide = format!("{head}states: 4096\nactions: 2\nobservations: 4096\nO: * : * : * 0.5\n");
    check_error(&wide, 6, too_large("the table entries written", MAX_POMDP_ENTRIES));
    // At the bounds a file still parses (here only to its first missing piece).
    let at_count = format!("{head}states: {MAX_POMDP_COUNT}\nactions: 1\nobservations: 1\n");
    assert!(matches!(parse_pomdp(&at_count).unwrap_err().kind, ParseErrorKind::RowSum { .. }));
}
