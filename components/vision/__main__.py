from components.vision.component import Vision
from components.sdk.runner import serve_main

if __name__ == "__main__":
    serve_main(Vision)
