"""Password policy for passwords a person chooses (not the generated one-time ones).

Three rules, checked in this order, each with a message that names it:

1. at least :data:`MIN_LENGTH` characters (and at most :data:`MAX_LENGTH`);
2. not containing the user name (ignoring case; names under 3 characters excepted);
3. not a common or easily guessed password: a `zxcvbn <https://pypi.org/project/zxcvbn/>`_
   strength score of at least :data:`MIN_SCORE` out of 4. zxcvbn ranks a password against
   its frequency lists (common passwords, words, names), keyboard patterns, repeats,
   sequences and dates, and the user name given as a user input.
"""

from __future__ import annotations

from zxcvbn import zxcvbn

from app.services.errors import InvalidInput

__all__ = ["check_password", "MIN_LENGTH", "MAX_LENGTH", "MIN_SCORE", "POLICY_HINT"]

MIN_LENGTH = 10
MAX_LENGTH = 256
#: zxcvbn scores 0 to 4; 3 means "safely unguessable" (about 10^8 guesses and more).
MIN_SCORE = 3
#: zxcvbn's run time grows with the length; its authors suggest scoring a prefix.
_SCORED_PREFIX = 100
#: Shorter user names (``"al"``) occur by chance in good passwords, so they do not count.
_MIN_NAME_IN_PASSWORD = 3

#: One line for the password forms.
POLICY_HINT = (f"at least {MIN_LENGTH} characters, not containing your user name, "
               "not a common or easily guessed password")


def check_password(password: str, username: str, *, field: str = "password") -> None:
    """Refuse a chosen password that breaks the policy.

    Parameters
    ----------
    password : str
        The password chosen by the person (or the administrator).
    username : str
        The account's user name, which the password must not contain.
    field : str
        Form field named in the error.

    Raises
    ------
    InvalidInput
        With a message naming the rule that was broken.
    """
    if len(password) < MIN_LENGTH:
        raise InvalidInput(f"the password must have at least {MIN_LENGTH} characters "
                           f"(it has {len(password)})", field=field)
    if len(password) > MAX_LENGTH:
        raise InvalidInput(f"the password must have at most {MAX_LENGTH} characters",
                           field=field)
    name = username.strip().casefold()
    if len(name) >= _MIN_NAME_IN_PASSWORD and name in password.casefold():
        raise InvalidInput("the password must not contain the user name", field=field)
    result = zxcvbn(password[:_SCORED_PREFIX], user_inputs=[username])
    if int(result["score"]) < MIN_SCORE:
        warning = str(result["feedback"].get("warning") or "").strip()
        detail = f" ({warning.rstrip('.')})" if warning else ""
        raise InvalidInput(
            f"the password must not be a common or easily guessed password{detail}; "
            "add more uncommon words or characters", field=field)
