//! Large trajectory files parsed on every core. The files' bytes, end to end, are cut into
//! one share per thread; a share may end inside a file (at a byte offset), so that a pair
//! of a 1,000,000-line GT and a 333,334-line estimate keeps both cores busy, while two files
//! of the same size are read whole, one on each core. Each part of a file is parsed on its
//! own (positional reads, so no shared file cursor) and the parts are appended in file order
//! by the thread that finishes a file's last part. A thread out of work takes a part another
//! has queued, or the back half of what another has not yet read of its part, so that the
//! threads finish together however their cores' speeds vary (they do, on this machine's
//! virtual CPUs, by up to a half from one run to the next). Line numbers, warnings and
//! errors are those of a parse on one thread (the tests compare the two on many cuts): the
//! first error in the file wins, a part's line numbers are shifted by the lines before it,
//! and the checks that span two parts (stamp order, repeated stamps, the pose limit) are made
//! where they meet ([`PoseSink::append`]).

use std::collections::VecDeque;
use std::fs::File;
use std::io::Read;
use std::os::unix::fs::FileExt;
use std::sync::{Mutex, MutexGuard, PoisonError};

use super::{Format, PoseSink, detect, for_each_line_until, parse_sequential};
use crate::error::{ParseError, ParseErrorKind};
use crate::formats::Parsed;

/// A file is cut only where each part has at least this many bytes.
pub(super) const MIN_PART: u64 = 4 << 20;
/// The bytes read to learn the format of a file that is cut (its first data line).
const HEAD: u64 = 64 << 10;

/// One file to parse: the name used in messages, the open file, its format.
pub struct Input<'a> {
    pub name: &'a str,
    pub file: &'a File,
    pub format: Format,
}

/// A part of a file: `file`'s bytes `start..end`, the lines that start there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Part {
    file: usize,
    start: u64,
    end: u64,
}

/// Cuts files of `lens` bytes into parts for `threads` threads (each thread's parts in
/// order); `whole[i]` files are never cut. Parts are at least [`MIN_PART`] bytes where a
/// file is cut.
fn plan(lens: &[u64], whole: &[bool], threads: usize, min_part: u64) -> Vec<Vec<Part>> {
    let threads = threads.max(1);
    let share = lens.iter().sum::<u64>().div_ceil(threads as u64);
    let mut out = vec![Vec::new(); threads];
    let (mut t, mut budget) = (0, share);
    for (file, (&len, &whole)) in lens.iter().zip(whole).enumerate() {
        if len == 0 {
            out[t].push(Part {
                file,
                start: 0,
                end: 0,
            });
            continue;
        }
        let mut start = 0;
        while start < len {
            let last = t + 1 == threads;
            let mut end = if last || whole {
                len
            } else {
                (start + budget).min(len)
            };
            if len - end < min_part {
                end = len;
            }
            if end < len && end - start < min_part {
                // Too little room left in this share to start a part: the next thread.
                t += 1;
                budget = share;
                continue;
            }
            // Where the file's rest is less than a share, the next thread reads it first and
            // goes on to other files: this part then ends a sixteenth of that rest earlier
            // (about the time appending the rest takes, against reading it: on the `rate`
            // pair 6 to 10 ms for the GT's last 390,000 poses), so that its thread appends
            // the file's later parts while the next thread still reads, instead of both
            // finishing together and the append waiting for both (what is left is shared out
            // at the end, [`run`]). A quarter was 3 ms slower there at the tenth percentile.
            let early = end < len && len - end < share;
            if early {
                end -= ((len - end) / 16).min(end - start - min_part);
            }
            out[t].push(Part { file, start, end });
            budget = budget.saturating_sub(end - start);
            start = end;
            if (early || budget < min_part) && !last {
                t += 1;
                budget = share;
            }
        }
    }
    out
}

/// Reads a file from a byte offset with positional reads.
struct At<'a> {
    file: &'a File,
    pos: u64,
}

impl Read for At<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.file.read_at(buf, self.pos)?;
        self.pos += n as u64;
        Ok(n)
    }
}

/// One part's result: its sink, the number of lines it read, and the error it stopped at.
struct PartResult<'a> {
    sink: PoseSink<'a>,
    lines: usize,
    error: Option<ParseError>,
}

/// Parses `inputs` on `threads` threads; one result per input, in order.
pub(super) fn parse_all(
    inputs: &[Input<'_>],
    max_poses: usize,
    threads: usize,
    min_part: u64,
) -> Vec<Result<Parsed, ParseError>> {
    let lens: Vec<u64> = inputs
        .iter()
        .map(|i| i.file.metadata().map_or(0, |m| m.len()))
        .collect();
    // A file that may be cut needs its format before its later parts are read.
    let formats: Vec<Option<Format>> = inputs
        .iter()
        .zip(&lens)
        .map(|(i, &len)| (len >= 2 * min_part).then(|| known_format(i)).flatten())
        .collect();
    let whole: Vec<bool> = formats.iter().map(Option::is_none).collect();
    let parts = plan(&lens, &whole, threads, min_part);
    run(inputs, max_poses, &lens, &formats, &parts, grain(min_part))
}

/// The bytes a reader claims at a time, and half the least a thread takes from another:
/// an eighth of the smallest part a plan cuts (512 KiB, about 2 ms of reading here).
fn grain(min_part: u64) -> u64 {
    (min_part / 8).max(1)
}

/// The part a thread is reading, as the others see it: the lines that start in
/// `..end`, of which its reader has claimed those before `claimed`. A thread out of work
/// takes the back half of `claimed..end` as a part of its own, moving `end` down.
#[derive(Debug, Clone, Copy)]
struct Slot {
    file: usize,
    claimed: u64,
    end: u64,
}

impl Slot {
    fn of(part: Part) -> Self {
        Self {
            file: part.file,
            claimed: part.start,
            end: part.end,
        }
    }
}

/// A thread's work: the part it reads, and the parts it is to read next (which a thread
/// out of work takes whole, from the back).
struct Share {
    reading: Option<Slot>,
    queue: VecDeque<Part>,
}

/// A file's parts read so far, and how many are still to be read.
struct FileParts<'a> {
    unread: usize,
    done: Vec<(Part, PartResult<'a>)>,
}

/// What the threads of one [`run`] share.
struct Work<'i, 'a> {
    inputs: &'i [Input<'a>],
    lens: &'i [u64],
    formats: &'i [Option<Format>],
    max_poses: usize,
    grain: u64,
    shares: Vec<Mutex<Share>>,
    files: Vec<Mutex<FileParts<'a>>>,
    results: Vec<Mutex<Option<Result<Parsed, ParseError>>>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A thread that panicked holding a lock makes the whole parse panic when it is joined.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl<'i, 'a> Work<'i, 'a> {
    /// The work of reading `parts` (one list per thread) of `inputs`.
    fn new(
        inputs: &'i [Input<'a>],
        max_poses: usize,
        lens: &'i [u64],
        formats: &'i [Option<Format>],
        parts: &[Vec<Part>],
        grain: u64,
    ) -> Self {
        let mut unread = vec![0; inputs.len()];
        for p in parts.iter().flatten() {
            unread[p.file] += 1;
        }
        Self {
            inputs,
            lens,
            formats,
            max_poses,
            grain,
            shares: parts
                .iter()
                .map(|mine| {
                    Mutex::new(Share {
                        reading: None,
                        queue: mine.iter().copied().collect(),
                    })
                })
                .collect(),
            files: unread
                .into_iter()
                .map(|unread| {
                    Mutex::new(FileParts {
                        unread,
                        done: Vec::new(),
                    })
                })
                .collect(),
            results: inputs.iter().map(|_| Mutex::new(None)).collect(),
        }
    }

    /// Reads the parts of thread `me`'s share, then parts taken from the others, until no
    /// thread has anything left to share. Each file is assembled by the thread that finishes
    /// its last part, while the others may still be reading: on the benchmark's `rate` pair,
    /// the GT's parts are appended while the estimate is read.
    fn work(&self, me: usize) {
        loop {
            let own = {
                let mut share = lock(&self.shares[me]);
                let part = share.queue.pop_front();
                share.reading = part.map(Slot::of);
                part
            };
            let Some(part) = own.or_else(|| self.take(me)) else {
                return;
            };
            let (part, result) = self.read(me, part);
            self.finish(part, result);
        }
    }

    /// A part for thread `me` from another thread's share: the last of its queue, or else
    /// the back half of the unclaimed bytes of the part it reads (at least two grains, in a
    /// file whose format is known), from the thread with the most of them.
    fn take(&self, me: usize) -> Option<Part> {
        let unclaimed = |s: &Share| {
            s.reading
                .filter(|s| self.formats[s.file].is_some())
                .map_or(0, |s| s.end.saturating_sub(s.claimed))
        };
        loop {
            let others = (0..self.shares.len()).filter(|&t| t != me);
            if let Some(part) = others
                .clone()
                .find_map(|t| lock(&self.shares[t]).queue.pop_back())
            {
                lock(&self.shares[me]).reading = Some(Slot::of(part));
                return Some(part);
            }
            let (victim, most) = others
                .map(|t| (t, unclaimed(&lock(&self.shares[t]))))
                .max_by_key(|&(_, n)| n)?;
            if most < 2 * self.grain {
                return None;
            }
            let mut share = lock(&self.shares[victim]);
            if unclaimed(&share) < 2 * self.grain {
                continue; // claimed or taken meanwhile: look again
            }
            let Some(s) = share.reading.as_mut() else {
                continue;
            };
            let cut = s.claimed + (s.end - s.claimed) / 2;
            let part = Part {
                file: s.file,
                start: cut,
                end: s.end,
            };
            // Counted before the victim can see its part end earlier, so that the file is
            // not assembled without this part.
            lock(&self.files[s.file]).unread += 1;
            s.end = cut;
            drop(share);
            lock(&self.shares[me]).reading = Some(Slot::of(part));
            return Some(part);
        }
    }

    /// Reads `part` on thread `me`, claiming its bytes from the thread's share as it goes;
    /// returns the part as read (its end moved down where another thread took the rest).
    fn read(&self, me: usize, part: Part) -> (Part, PartResult<'a>) {
        let input = &self.inputs[part.file];
        let format = self.formats[part.file].unwrap_or(input.format);
        let share = &self.shares[me];
        let grain = self.grain;
        let claim = |at: u64| {
            let mut share = lock(share);
            let Some(s) = share.reading.as_mut() else {
                unreachable!("a thread's share holds the part it reads");
            };
            if at < s.end {
                s.claimed = s.claimed.max(at.saturating_add(grain).min(s.end));
            }
            s.claimed.max(at.min(s.end))
        };
        let result = read_part(
            input.name,
            input.file,
            part,
            self.lens[part.file],
            format,
            self.max_poses,
            claim,
        );
        let mut share = lock(share);
        let end = share.reading.map_or(part.end, |s| s.end);
        // Nothing of a part is left to take once its reader stops (at its end, or at an error).
        share.reading = None;
        (Part { end, ..part }, result)
    }

    /// Files a part read; the last of a file's parts assembles the file.
    fn finish(&self, part: Part, result: PartResult<'a>) {
        let mut file = lock(&self.files[part.file]);
        file.done.push((part, result));
        file.unread -= 1;
        if file.unread > 0 {
            return;
        }
        let mut done = std::mem::take(&mut file.done);
        drop(file);
        done.sort_by_key(|(p, _)| p.start);
        let input = &self.inputs[part.file];
        let cut = done.len() > 1;
        let assembled = assemble(done.into_iter().map(|(_, r)| r)).or_else(|e| {
            if cut && matches!(e.kind, ParseErrorKind::TooManyPoses { .. }) {
                // The limit's message names the line of the first pose over it, which only
                // a file read whole knows.
                let from_start = At {
                    file: input.file,
                    pos: 0,
                };
                parse_sequential(
                    input.name,
                    from_start,
                    self.lens[part.file],
                    input.format,
                    self.max_poses,
                )
            } else {
                Err(e)
            }
        });
        *lock(&self.results[part.file]) = Some(assembled);
    }
}

/// Reads `parts` (one list per thread) of `inputs` (`lens` bytes, `formats` where known),
/// a thread out of work taking half of what another has left in grains of `grain` bytes,
/// and assembles each file.
fn run(
    inputs: &[Input<'_>],
    max_poses: usize,
    lens: &[u64],
    formats: &[Option<Format>],
    parts: &[Vec<Part>],
    grain: u64,
) -> Vec<Result<Parsed, ParseError>> {
    let work = Work::new(inputs, max_poses, lens, formats, parts, grain);
    std::thread::scope(|s| {
        // A thread only for a share with parts: small files are read whole on this one.
        let work = &work;
        let handles: Vec<_> = parts
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(_, mine)| !mine.is_empty())
            .map(|(t, _)| s.spawn(move || work.work(t)))
            .collect();
        work.work(0);
        for h in handles {
            h.join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        }
    });
    work.results
        .into_iter()
        .map(|r| {
            r.into_inner()
                .unwrap_or_else(PoisonError::into_inner)
                .unwrap_or_else(|| unreachable!("every file has a part"))
        })
        .collect()
}

/// The format of `input`'s data lines, from its first data line within [`HEAD`] bytes;
/// `None` when there is none or it fits no format (the file is then read on one thread,
/// which reports it).
fn known_format(input: &Input<'_>) -> Option<Format> {
    if input.format != Format::Auto {
        return Some(input.format);
    }
    let mut found = None;
    let from_start = At {
        file: input.file,
        pos: 0,
    };
    // Stops at the first data line (the error only ends the reading).
    let _ = for_each_line_until(
        input.name,
        from_start,
        true,
        |_| HEAD,
        |_, line| {
            found = Some(detect(input.name, line));
            Err(ParseError {
                file: String::new(),
                line: None,
                kind: ParseErrorKind::Empty,
            })
        },
    );
    found.and_then(Result::ok)
}

/// Appends a file's parts in order: the first error in the file, or the whole file.
fn assemble<'a>(mut parts: impl Iterator<Item = PartResult<'a>>) -> Result<Parsed, ParseError> {
    let Some(first) = parts.next() else {
        unreachable!("every file has a part");
    };
    if let Some(e) = first.error {
        return Err(e);
    }
    let (mut head, mut lines) = (first.sink, first.lines);
    for part in parts {
        head.append(part.sink, lines)?;
        if let Some(mut e) = part.error {
            e.line = e.line.map(|l| l + lines);
            return Err(e);
        }
        lines += part.lines;
    }
    head.finish()
}

/// Reads the lines that start in `part` (after the first, its first line is the one after
/// the first `\n` at or after `start - 1`), up to the end `claim` gives: called with the
/// offset of a line that starts at or after the end it last gave, it returns the new end.
fn read_part<'a>(
    name: &'a str,
    file: &File,
    part: Part,
    len: u64,
    format: Format,
    max_poses: usize,
    mut claim: impl FnMut(u64) -> u64,
) -> PartResult<'a> {
    // The first part has room for the whole file's poses: the others are appended to it.
    let room = if part.start == 0 {
        len
    } else {
        part.end - part.start
    };
    let mut sink = PoseSink::new(name, format, max_poses, room);
    let io = |e: std::io::Error| ParseError {
        file: name.to_owned(),
        line: None,
        kind: ParseErrorKind::Io(e.to_string()),
    };
    let begin = if part.start == 0 {
        Ok(0)
    } else {
        line_start(file, part.start).map_err(io)
    };
    let result = begin.and_then(|begin| {
        // The claims are file offsets; the reader's are from `begin`.
        let limit = |at: u64| claim(begin + at).saturating_sub(begin);
        for_each_line_until(
            name,
            At { file, pos: begin },
            part.start == 0,
            limit,
            |n, l| sink.line(n, l),
        )
    });
    match result {
        Ok(lines) => PartResult {
            sink,
            lines,
            error: None,
        },
        Err(e) => PartResult {
            sink,
            lines: 0,
            error: Some(e),
        },
    }
}

/// The offset of the first line that starts at or after `start` (> 0): just after the first
/// `\n` at or after `start - 1`, or the file's end.
fn line_start(file: &File, start: u64) -> std::io::Result<u64> {
    let mut buf = [0u8; 4096];
    let mut pos = start - 1;
    loop {
        let n = file.read_at(&mut buf, pos)?;
        if n == 0 {
            return Ok(pos);
        }
        if let Some(i) = buf[..n].iter().position(|&b| b == b'\n') {
            return Ok(pos + i as u64 + 1);
        }
        pos += n as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::parse_reader;

    /// Parses `text` (written to a file named `name`) on `threads` threads in parts of at
    /// least `min_part` bytes, and on one thread: the two must agree in everything.
    fn agree(
        name: &str,
        text: &[u8],
        format: Format,
        max_poses: usize,
        threads: usize,
        min_part: u64,
    ) {
        let dir = std::env::temp_dir().join(format!(
            "slamboard-parallel-{}-{threads}-{min_part}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        let file = File::open(&path).expect("open");
        let input = Input {
            name,
            file: &file,
            format,
        };
        let mut got = if threads == 0 {
            // `min_part` is then a step: the file is cut every `min_part` bytes, the parts
            // dealt to threads 1 to 3, so that every line in turn starts a part, while
            // thread 0 has none of its own and takes its work from the others (whole parts
            // from their queues, then halves of the parts they read).
            let len = text.len() as u64;
            let starts: Vec<u64> = (0..len.max(1))
                .step_by(usize::try_from(min_part).unwrap_or(1).max(1))
                .collect();
            let mut parts: Vec<Vec<Part>> = vec![Vec::new(); 4];
            for (i, &start) in starts.iter().enumerate() {
                let end = starts.get(i + 1).copied().unwrap_or(len);
                parts[1 + i % 3].push(Part {
                    file: 0,
                    start,
                    end,
                });
            }
            let formats = [known_format(&input)];
            if formats[0].is_none() {
                return;
            }
            run(
                &[input],
                max_poses,
                &[len],
                &formats,
                &parts,
                grain(min_part),
            )
        } else {
            parse_all(&[input], max_poses, threads, min_part)
        };
        let want = parse_reader(name, text, format, max_poses);
        let got = got.pop().expect("one result");
        match (got, want) {
            (Ok(g), Ok(w)) => {
                assert_eq!(
                    g.trajectory, w.trajectory,
                    "{name} on {threads} in {min_part}"
                );
                assert_eq!(g.format, w.format);
                assert_eq!(g.warnings, w.warnings, "{name} on {threads} in {min_part}");
            }
            (Err(g), Err(w)) => assert_eq!(g, w, "{name} on {threads} in {min_part}"),
            (g, w) => panic!(
                "{name} on {threads} in {min_part}: {:?} against {:?}",
                g.err(),
                w.err()
            ),
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    fn real(name: &str) -> Vec<u8> {
        let dir =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real");
        std::fs::read(dir.join(name)).expect("the real test data beside the repository")
    }

    #[test]
    fn real_files_cut_anywhere_parse_as_on_one_thread() {
        for name in [
            "fr2_desk_groundtruth.txt",
            "V102_groundtruth.csv",
            "KITTI_00_gt.txt",
        ] {
            let text = real(name);
            let len = text.len() as u64;
            for (threads, min_part) in [(2, len / 2), (3, len / 7), (4, 1000), (2, 61)] {
                agree(name, &text, Format::Auto, 2_000_000, threads, min_part);
            }
        }
    }

    #[test]
    fn what_spans_two_parts_is_found_as_on_one_thread() {
        let pose = |t: f64| format!("{t:.6} 1.0 2.0 3.0 0.0 0.0 0.0 1.0\n");
        let mut lines: Vec<String> = (0..400).map(|i| pose(f64::from(i) * 0.1)).collect();
        let base = lines.concat();
        let mut cases: Vec<(&str, String)> = vec![("plain", base.clone())];
        // comments, blank lines, CRLF, a BOM, no final line end
        let mut mixed = String::from("\u{feff}# header\n\n");
        for (i, l) in lines.iter().enumerate() {
            if i % 37 == 0 {
                mixed.push_str("   # a comment\r\n\r\n");
            }
            mixed.push_str(&l.replace('\n', "\r\n"));
        }
        mixed.pop();
        mixed.pop();
        cases.push(("mixed", mixed));
        // a repeated stamp, a non-unit quaternion, a decreasing stamp, a bad number
        lines[201] = pose(20.0);
        lines[202] = lines[202].replace("1.0\n", "1.5\n");
        cases.push(("repeat", lines.concat()));
        let mut decreasing = lines.clone();
        decreasing[300] = pose(1.0);
        cases.push(("decreasing", decreasing.concat()));
        let mut bad = lines.clone();
        bad[350] = "35.0 1.0 2.x 3.0 0.0 0.0 0.0 1.0\n".to_owned();
        cases.push(("bad", bad.concat()));
        let mut long = lines.clone();
        long[120] = format!("12.0 {}\n", "1".repeat(5000));
        cases.push(("long", long.concat()));
        for (what, text) in &cases {
            let len = text.len() as u64;
            for threads in [2, 3, 5] {
                for min_part in [40, 97, 1024, len / 3, len] {
                    agree(
                        &format!("{what}.txt"),
                        text.as_bytes(),
                        Format::Auto,
                        2_000_000,
                        threads,
                        min_part,
                    );
                    agree(
                        &format!("{what}.txt"),
                        text.as_bytes(),
                        Format::Tum,
                        2_000_000,
                        threads,
                        min_part,
                    );
                }
                // the pose limit, reached in a later part
                agree(
                    &format!("{what}.txt"),
                    text.as_bytes(),
                    Format::Tum,
                    250,
                    threads,
                    97,
                );
            }
            // cut every 7 or 45 bytes (about a line): every line starts a part in turn
            for step in [7, 45, 46] {
                agree(
                    &format!("{what}.txt"),
                    text.as_bytes(),
                    Format::Auto,
                    2_000_000,
                    0,
                    step,
                );
                agree(
                    &format!("{what}.txt"),
                    text.as_bytes(),
                    Format::Tum,
                    250,
                    0,
                    step,
                );
            }
        }
        agree("empty.txt", b"", Format::Auto, 100, 2, 10);
        agree(
            "comments.txt",
            "# nothing\n".repeat(50).as_bytes(),
            Format::Auto,
            100,
            2,
            40,
        );
    }

    fn part(file: usize, start: u64, end: u64) -> Part {
        Part { file, start, end }
    }

    #[test]
    fn a_thread_out_of_work_takes_a_queued_part_then_half_of_what_another_reads() {
        let dir = std::env::temp_dir().join(format!("slamboard-take-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("gt.txt");
        std::fs::write(&path, "0 1 2 3 0 0 0 1\n".repeat(100)).expect("write");
        let file = File::open(&path).expect("open");
        let inputs = [Input {
            name: "gt.txt",
            file: &file,
            format: Format::Tum,
        }];
        let (lens, formats) = ([1600], [Some(Format::Tum)]);
        let parts = [vec![], vec![part(0, 0, 800), part(0, 800, 1600)]];
        let work = Work::new(&inputs, 1000, &lens, &formats, &parts, 100);
        // Thread 1 reads its first part and has claimed its first 100 bytes.
        let own = lock(&work.shares[1]).queue.pop_front();
        lock(&work.shares[1]).reading = own.map(|p| Slot {
            claimed: 100,
            ..Slot::of(p)
        });
        // Thread 0 has nothing: the last queued part first, whole.
        assert_eq!(work.take(0), Some(part(0, 800, 1600)));
        lock(&work.shares[0]).reading = None;
        // Then the back half of the 700 unclaimed bytes, counted as one more part to read.
        assert_eq!(work.take(0), Some(part(0, 450, 800)));
        assert_eq!(lock(&work.shares[1]).reading.map(|s| s.end), Some(450));
        assert_eq!(lock(&work.files[0]).unread, 3);
        lock(&work.shares[0]).reading = None;
        // 350 bytes left, then 175 (two grains is the least shared), then nothing.
        assert_eq!(work.take(0), Some(part(0, 275, 450)));
        lock(&work.shares[0]).reading = None;
        assert_eq!(work.take(0), None);
        // A part of a file whose format is not known is taken whole, never cut.
        let unknown = [None];
        let work = Work::new(&inputs, 1000, &lens, &unknown, &parts, 100);
        assert_eq!(work.take(0), Some(part(0, 800, 1600)));
        lock(&work.shares[0]).reading = None;
        let own = lock(&work.shares[1]).queue.pop_front();
        lock(&work.shares[1]).reading = own.map(Slot::of);
        assert_eq!(work.take(0), None);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_pair_of_equal_files_is_read_whole_one_on_each_thread() {
        let parts = plan(&[100, 100], &[false, false], 2, 10);
        assert_eq!(parts, [vec![part(0, 0, 100)], vec![part(1, 0, 100)]]);
    }

    #[test]
    fn a_large_file_beside_a_small_one_is_shared_between_the_threads() {
        // The even cut would be at 200; the first part ends a sixteenth of the rest (100)
        // earlier, so that its thread can append the rest while the other reads file 1.
        let parts = plan(&[300, 100], &[false, false], 2, 10);
        assert_eq!(
            parts,
            [
                vec![part(0, 0, 194)],
                vec![part(0, 194, 300), part(1, 0, 100)]
            ]
        );
        // One file: cut in halves, its rest being the whole of the second share.
        let parts = plan(&[300], &[false], 2, 10);
        assert_eq!(parts, [vec![part(0, 0, 150)], vec![part(0, 150, 300)]]);
        // Never cut: read whole by the first thread.
        let parts = plan(&[300, 100], &[true, false], 2, 10);
        assert_eq!(parts, [vec![part(0, 0, 300)], vec![part(1, 0, 100)]]);
    }

    #[test]
    fn every_byte_of_every_file_is_in_exactly_one_part() {
        for threads in 1..5 {
            for lens in [
                vec![1, 2, 3],
                vec![1000, 7],
                vec![7, 1000, 55],
                vec![0, 64, 0],
            ] {
                let parts = plan(&lens, &vec![false; lens.len()], threads, 8);
                for (f, &len) in lens.iter().enumerate() {
                    let mut mine: Vec<Part> = parts
                        .iter()
                        .flatten()
                        .filter(|p| p.file == f)
                        .copied()
                        .collect();
                    mine.sort_by_key(|p| p.start);
                    let mut pos = 0;
                    for p in &mine {
                        assert_eq!(p.start, pos, "{lens:?} on {threads}: {parts:?}");
                        assert!(p.end > p.start || len == 0);
                        pos = p.end;
                    }
                    assert_eq!(pos, len, "{lens:?} on {threads}: {parts:?}");
                }
            }
        }
    }
}
