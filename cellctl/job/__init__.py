"""Jobs: the journal that makes streaming resumable, and the resume planner."""
