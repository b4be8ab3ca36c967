from components.dynamics.component import Dynamics
from components.sdk.runner import serve_main

if __name__ == "__main__":
    serve_main(Dynamics)
