//! A viewer's subscriptions to the channels of the live view, capped.
use std::collections::BTreeMap;

use serde_json::Value;

use super::MAX_SUBSCRIPTIONS;

/// A viewer's subscriptions: subscription id -> channel id, at most [`MAX_SUBSCRIPTIONS`].
#[derive(Debug, Default)]
pub(super) struct Subscriptions {
    by_id: BTreeMap<u32, u16>,
}

/// What one subscribe message did.
#[derive(Debug, Default, PartialEq, Eq)]
pub(super) struct Subscribed {
    added: usize,
    /// Entries that name no channel of the log or are not {id, channelId}, and the first.
    malformed: usize,
    first_malformed: Option<String>,
    /// Entries refused because the viewer holds [`MAX_SUBSCRIPTIONS`].
    over_limit: usize,
}

impl Subscriptions {
    /// Adds the entries of a subscribe's `subscriptions` (an id already held moves to the
    /// entry's channel).
    pub(super) fn subscribe(&mut self, list: &[Value]) -> Subscribed {
        let mut r = Subscribed::default();
        for s in list {
            let id = s
                .get("id")
                .and_then(Value::as_u64)
                .and_then(|i| u32::try_from(i).ok());
            let ch = s.get("channelId").and_then(Value::as_u64);
            match (id, ch) {
                (Some(id), Some(ch))
                    if super::super::CHANNELS.iter().any(|t| t.id() as u64 == ch) =>
                {
                    if self.by_id.len() >= MAX_SUBSCRIPTIONS && !self.by_id.contains_key(&id) {
                        r.over_limit += 1;
                    } else {
                        self.by_id.insert(id, ch as u16);
                        r.added += 1;
                    }
                }
                _ => {
                    r.malformed += 1;
                    if r.first_malformed.is_none() {
                        let mut text = s.to_string();
                        if text.len() > 200 {
                            let mut cut = 200;
                            while !text.is_char_boundary(cut) {
                                cut -= 1;
                            }
                            text.truncate(cut);
                            text.push_str("...");
                        }
                        r.first_malformed = Some(text);
                    }
                }
            }
        }
        r
    }

    pub(super) fn unsubscribe(&mut self, ids: &[Value]) {
        for id in ids.iter().filter_map(Value::as_u64) {
            if let Ok(id) = u32::try_from(id) {
                self.by_id.remove(&id);
            }
        }
    }

    /// The subscription ids on `channel`.
    pub(super) fn of(&self, channel: u16) -> impl Iterator<Item = u32> + '_ {
        self.by_id
            .iter()
            .filter(move |(_, &c)| c == channel)
            .map(|(&s, _)| s)
    }
}

impl Subscribed {
    /// The one status a subscribe gets when some of it was refused.
    pub(super) fn complaint(&self) -> Option<String> {
        let mut parts = Vec::new();
        if self.malformed > 0 {
            parts.push(format!(
                "{} entries name no channel of the log or are not {{\"id\", \"channelId\"}} \
                 (the first: {})",
                self.malformed,
                self.first_malformed.as_deref().unwrap_or("")
            ));
        }
        if self.over_limit > 0 {
            parts.push(format!(
                "{} entries were refused: a viewer holds at most {MAX_SUBSCRIPTIONS} \
                 subscriptions (unsubscribe some first)",
                self.over_limit
            ));
        }
        (!parts.is_empty()).then(|| format!("subscribe: {}", parts.join("; ")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::runlog::Topic;
    use serde_json::json;

    /// A subscribe beyond the cap adds nothing past it and says so once, however many
    /// entries it has; ids are kept by id, so re-subscribing an id moves it, and unsubscribe
    /// removes exactly the ids named.
    #[test]
    fn subscriptions_are_capped_and_a_subscribe_gets_one_complaint() {
        let mut subs = Subscriptions::default();
        let ch = Topic::State.id() as u64;
        let list: Vec<Value> = (0..5000)
            .map(|i| json!({"id": i, "channelId": ch}))
            .chain([json!({"id": 9, "channelId": 999}), json!("junk")])
            .collect();
        let r = subs.subscribe(&list);
        assert_eq!(r.added, MAX_SUBSCRIPTIONS);
        assert_eq!(r.over_limit, 5000 - MAX_SUBSCRIPTIONS);
        assert_eq!(r.malformed, 2);
        let why = r.complaint().unwrap();
        assert!(why.contains("at most 64 subscriptions"), "{why}");
        assert!(
            why.contains(r#"the first: {"channelId":999,"id":9}"#),
            "{why}"
        );
        assert_eq!(subs.of(Topic::State.id()).count(), MAX_SUBSCRIPTIONS);
        // An id held moves to another channel even at the cap.
        let r = subs.subscribe(&[json!({"id": 3, "channelId": Topic::Command.id()})]);
        assert_eq!((r.added, r.complaint()), (1, None));
        assert_eq!(subs.of(Topic::Command.id()).collect::<Vec<_>>(), [3]);
        subs.unsubscribe(&[json!(3), json!(4), json!(1u64 << 40)]);
        assert_eq!(subs.of(Topic::Command.id()).count(), 0);
        assert_eq!(subs.of(Topic::State.id()).count(), MAX_SUBSCRIPTIONS - 2);
    }
}
