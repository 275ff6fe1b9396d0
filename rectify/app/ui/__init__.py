"""The app's Streamlit sections: every module here draws widgets. The state they show lives
in plain modules of :mod:`rectify.app` (state, edits, history, project archive), tested without a browser."""
