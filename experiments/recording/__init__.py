"""What a run captures of its episodes: Rerun recordings (:mod:`.recorder`), MP4 videos
(:mod:`.video`), which episodes are captured (:mod:`.selection`) and where the captures of a
run go (:mod:`.capture`)."""
