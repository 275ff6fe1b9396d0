"""The Streamlit app's sections (streamlit pages and widgets) and the plain, testable state behind them."""
