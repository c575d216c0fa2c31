//! Audio front end: WAV reading and the 25 eGeMAPS low-level descriptors, offline and streaming.
