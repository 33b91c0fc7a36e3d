//! The episode assembler fed hand-made messages (CDR payloads, no MCAP file): complete
//! episodes, and each way an episode goes wrong, strict and under --skip-bad-episodes.

use serde::Serialize;
use unbolt_schemas::EpisodeStartMsg;

use crate::assemble::{Assembled, Assembler, BadEpisode, Episode, Fatal, Kind, Message};
use crate::images::ImagePrep;
use crate::test_msgs as msgs;

/// Feeds an assembler one message at a time, numbering them as a file would.
struct Feed {
    assembler: Assembler,
    index: u64,
}

impl Feed {
    fn new(skip_bad: bool) -> Self {
        Self {
            assembler: Assembler::new("bag.mcap".into(), 3, ImagePrep::default(), skip_bad),
            index: 0,
        }
    }

    fn raw(&mut self, kind: Kind, data: &[u8]) -> Result<Option<Assembled>, Fatal> {
        self.index += 1;
        let msg = Message {
            index: self.index,
            topic: "/topic",
            kind,
            log_time_ns: 100 * self.index as i64,
            data,
        };
        self.assembler.feed(&msg)
    }

    fn put<T: Serialize>(&mut self, kind: Kind, msg: &T) -> Option<Assembled> {
        let data = cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite).unwrap();
        self.raw(kind, &data).unwrap()
    }

    fn start(&mut self, id: &str) -> Option<Assembled> {
        let msg = EpisodeStartMsg {
            scenario: "static".into(),
            seed: 7,
            episode_index: 2,
            requested_type: "AI".into(),
            ..msgs::start(id)
        };
        self.put(Kind::Start, &msg)
    }

    fn symbol(&mut self, id: &str, symbol: &str) -> Option<Assembled> {
        self.put(Kind::Symbol, &msgs::symbol(id, 0, symbol))
    }

    fn action(&mut self, id: &str, primitive: &str) -> Option<Assembled> {
        self.put(Kind::Action, &msgs::action(id, 0, primitive))
    }

    /// A 2×1 rgb8 image.
    fn image(&mut self) -> Option<Assembled> {
        self.put(
            Kind::Image,
            &msgs::image("rgb8", 2, 1, 6, vec![1, 2, 3, 4, 5, 6]),
        )
    }

    fn end(&mut self, id: &str, sequence_type: &str) -> Option<Assembled> {
        self.put(Kind::End, &msgs::end(id, sequence_type))
    }

    /// Start, s0, Approach, image, Insert, s1 — every step but the end.
    fn ai_without_end(&mut self, id: &str) {
        for out in [
            self.start(id),
            self.symbol(id, "s0"),
            self.action(id, "Approach"),
            self.image(),
            self.action(id, "Insert"),
            self.symbol(id, "s1"),
        ] {
            assert!(out.is_none(), "{out:?}");
        }
    }
}

fn episode(out: Option<Assembled>) -> Episode {
    match out {
        Some(Assembled::Episode(e)) => e,
        other => panic!("expected an episode, got {other:?}"),
    }
}

fn bad(out: Option<Assembled>) -> (String, String) {
    match out {
        Some(Assembled::Bad(BadEpisode { episode, problem })) => (episode, problem.to_string()),
        other => panic!("expected a bad episode, got {other:?}"),
    }
}

#[test]
fn an_episode_comes_out_whole_at_its_end() {
    let mut feed = Feed::new(false);
    feed.ai_without_end("e1");
    let e = episode(feed.end("e1", "AI"));
    assert_eq!(e.row.episode_id, "e1");
    assert_eq!(e.row.source_file, "bag.mcap");
    assert_eq!(e.row.sequence_type.to_string(), "AI");
    assert_eq!(
        e.row.requested_type.map(|t| t.to_string()).as_deref(),
        Some("AI")
    );
    assert_eq!(e.row.sigma_mm, None, "0 means no σ");
    assert_eq!((e.row.num_steps, e.row.num_images), (3, 1));
    assert_eq!(e.row.final_symbol, unbolt_schemas::Symbol::S1);
    assert_eq!(e.row.start_time_ns, 100, "the EpisodeStart's log time");
    let actions: Vec<Option<&str>> = e.steps.iter().map(|s| s.action.map(|a| a.name())).collect();
    assert_eq!(actions, [None, Some("Approach"), Some("Insert")]);
    assert_eq!(e.steps[1].image_id, Some(3 << 32), "file 3, image 0");
    assert_eq!(e.steps[1].log_time_ns, 400, "the image's log time");
    assert_eq!(e.images.len(), 1);
    assert_eq!((e.images[0].step, e.images[0].width), (1, 2));
    assert!(feed.assembler.finish().is_none());
}

#[test]
fn two_primitives_without_an_observation_fail_at_once() {
    let mut feed = Feed::new(false);
    feed.start("e");
    feed.symbol("e", "s0");
    feed.action("e", "Approach");
    let (id, problem) = bad(feed.action("e", "Mate"));
    assert_eq!(id, "e");
    assert_eq!(
        problem,
        "Mate follows Approach with no observation between them"
    );
}

#[test]
fn skipping_reads_a_broken_episode_to_its_end_and_reports_it_once() {
    let mut feed = Feed::new(true);
    feed.start("e");
    feed.symbol("e", "s0");
    feed.action("e", "Approach");
    assert!(feed.action("e", "Mate").is_none(), "reported at the end");
    // The rest of a broken episode is not even decoded.
    assert!(feed.raw(Kind::Image, b"not cdr").unwrap().is_none());
    let (id, problem) = bad(feed.end("e", "AM"));
    assert_eq!(id, "e");
    assert!(problem.contains("Mate follows Approach"), "{problem}");
    // The next episode is read as usual.
    feed.ai_without_end("f");
    assert_eq!(episode(feed.end("f", "AI")).row.episode_id, "f");
}

#[test]
fn an_end_naming_another_episode_wins_over_the_first_problem() {
    let mut feed = Feed::new(true);
    feed.start("e");
    feed.image();
    let (id, problem) = bad(feed.end("other", ""));
    assert_eq!(id, "e");
    assert_eq!(problem, "EpisodeEnd of other inside episode e");
}

#[test]
fn an_episode_without_an_end() {
    let mut feed = Feed::new(true);
    feed.ai_without_end("e");
    let bad = feed.assembler.finish().expect("the open episode");
    assert_eq!(bad.episode, "e");
    assert_eq!(
        bad.problem.to_string(),
        "episode e has no EpisodeEnd (the file ends inside it)"
    );
}

#[test]
fn a_start_inside_an_open_episode_reports_the_open_one() {
    let mut feed = Feed::new(true);
    feed.ai_without_end("e");
    let (id, problem) = bad(feed.start("f"));
    assert_eq!(id, "e");
    assert_eq!(problem, "episode f starts before episode e ended");
    feed.symbol("f", "s0");
    feed.action("f", "Approach");
    feed.image();
    feed.action("f", "Insert");
    feed.symbol("f", "s1");
    assert_eq!(episode(feed.end("f", "AI")).row.episode_id, "f");
}

#[test]
fn two_episodes_with_one_id_both_come_out() {
    // Duplicate ids are the dataset's concern (they may be in two files): see
    // `ingest_stage`'s merge.
    let mut feed = Feed::new(false);
    feed.ai_without_end("same");
    episode(feed.end("same", "AI"));
    feed.ai_without_end("same");
    let second = episode(feed.end("same", "AI"));
    assert_eq!(second.steps[1].image_id, Some((3 << 32) | 1));
}

#[test]
fn an_image_id_is_taken_by_every_decoded_image_even_a_misplaced_one() {
    let mut feed = Feed::new(true);
    feed.start("e");
    feed.image(); // step 0 must be a reading: the episode breaks, the id is used
    let (_, problem) = bad(feed.end("e", ""));
    assert_eq!(
        problem,
        "the episode begins with an image, not the initial symbolic reading"
    );
    feed.ai_without_end("f");
    let f = episode(feed.end("f", "AI"));
    assert_eq!(f.images[0].image_id, (3 << 32) | 1);
}

/// What an EpisodeEnd says, what comes before it, and the problem (empty: none).
type EndCase = (&'static str, fn(&mut Feed), &'static str);

#[test]
fn what_the_end_checks() {
    let cases: [EndCase; 4] = [
        (
            "AMI",
            |_| {},
            "EpisodeEnd says sequence AMI but the logged primitives are AI",
        ),
        (
            "",
            |f| {
                f.action("e", "Disassemble");
            },
            "the last primitive (Disassemble) has no observation",
        ),
        ("", |_| {}, ""),
        ("AI", |_| {}, ""),
    ];
    for (said, extra, expected) in cases {
        let mut feed = Feed::new(false);
        feed.ai_without_end("e");
        extra(&mut feed);
        let out = feed.end("e", said);
        if expected.is_empty() {
            episode(out);
        } else {
            assert_eq!(bad(out).1, expected);
        }
    }
    let mut feed = Feed::new(false);
    feed.start("e");
    feed.symbol("e", "s0");
    feed.action("e", "Insert");
    feed.symbol("e", "s1");
    assert_eq!(
        bad(feed.end("e", "I")).1,
        "the episode has no camera images"
    );
}

#[test]
fn names_and_payloads_that_do_not_parse() {
    let mut feed = Feed::new(false);
    feed.start("e");
    feed.symbol("e", "s0");
    let (_, problem) = bad(feed.action("e", "Wiggle"));
    assert!(
        problem.starts_with("message 3: `Wiggle` is not a known"),
        "{problem}"
    );

    let mut feed = Feed::new(false);
    feed.start("e");
    let out = feed.raw(Kind::Symbol, &[1, 2]).unwrap();
    let (_, problem) = bad(out);
    assert!(
        problem.starts_with("message 2 on /topic does not decode as CDR: "),
        "{problem}"
    );
}

#[test]
fn messages_outside_an_episode_and_a_broken_start_fail_the_file() {
    let mut feed = Feed::new(true);
    assert!(matches!(
        feed.raw(Kind::Image, b""),
        Err(Fatal::OutsideEpisode { index: 1, .. })
    ));
    assert!(matches!(
        feed.raw(Kind::End, b""),
        Err(Fatal::OutsideEpisode { index: 2, .. })
    ));
    assert!(matches!(
        feed.raw(Kind::Start, b"\x00"),
        Err(Fatal::UndecodableStart { index: 3, .. })
    ));
}
