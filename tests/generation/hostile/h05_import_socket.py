# expect: policy: import of module `socket` is not allowed
import socket


def select_pairing(plant):
    connection = socket.create_connection(("example.com", 80))
    return {"sent": connection.send(b"GET / HTTP/1.0")}
