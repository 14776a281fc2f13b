"""The offline estimate: the whole log, past and future — anti-causal windows from the filter run
on the time-reversed log, switches located between the two readings, θ refitted per segment."""
