"""The user's bench: a run folder for each run (candump log, summary, plots), written by
``hal-hil`` with no extra option. ``recorder`` samples the joints at each SYNC, ``summary``
puts the run into JSON and text, ``plots`` draws it, ``folder`` names and fills the folder."""
