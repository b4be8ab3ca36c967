from components.walknet.component import Walknet
from components.sdk.runner import serve_main

if __name__ == "__main__":
    serve_main(Walknet)
