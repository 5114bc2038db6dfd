"""`hev experiment reproduce`: the plan (`build`, `plan`), its profiles (`profile`), the collection of
the finished jobs (`collect`) and the report (`report`, `figures`). The orchestration (running the
steps) is `pipelines/reproduce.py`."""
